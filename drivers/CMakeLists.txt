add_library(ipg_driver_common STATIC driver_common.cpp)
target_link_libraries(ipg_driver_common PUBLIC ipg_solvers PRIVATE ipg_warnings)

function(ipg_driver name source)
  add_executable(${name} ${source})
  target_link_libraries(${name} PRIVATE ipg_driver_common ipg_warnings)
endfunction()

ipg_driver(ipg-sim ipg_sim.cpp)
ipg_driver(jelly_drop jelly_drop.cpp)
ipg_driver(stiff_impulse stiff_impulse.cpp)
