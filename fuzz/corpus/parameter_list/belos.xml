<ParameterList name="overrides">
  <ParameterList name="Belos">
    <Parameter name="Num Blocks" type="int" value="40"/>
    <Parameter name="Orthogonalization" type="string" value="ICGS"/>
  </ParameterList>
  <ParameterList name="MueLu">
    <Parameter name="verbosity" type="string" value="none"/>
    <Parameter name="smoother: type" type="string" value="CHEBYSHEV"/>
    <ParameterList name="smoother: params">
      <Parameter name="chebyshev: degree" type="int" value="3"/>
      <Parameter name="chebyshev: ratio eigenvalue" type="double" value="7.0"/>
    </ParameterList>
  </ParameterList>
</ParameterList>
