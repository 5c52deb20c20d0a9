<!-- gmg with Chebyshev smoothing before and after the coarse correction (the
     default smooths after it only): benchmarks/run.sh multigrid compares the two. -->
<ParameterList name="overrides">
  <ParameterList name="gmg">
    <Parameter name="smoothing" type="string" value="both"/>
  </ParameterList>
</ParameterList>
