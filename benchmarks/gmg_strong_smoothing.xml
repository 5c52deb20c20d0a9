<!-- gmg with Chebyshev degree 8 before and after the coarse correction (the default:
     degree 4, after it only): benchmarks/run.sh multigrid measures what the stronger
     smoother buys in Krylov iterations and costs in time. -->
<ParameterList name="overrides">
  <ParameterList name="gmg">
    <Parameter name="smoothing" type="string" value="both"/>
    <ParameterList name="smoother">
      <Parameter name="chebyshev: degree" type="int" value="8"/>
    </ParameterList>
  </ParameterList>
</ParameterList>
