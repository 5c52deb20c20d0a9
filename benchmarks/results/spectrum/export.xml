<ParameterList>
  <ParameterList name="MueLu">
    <ParameterList name="export data"><Parameter name="A" type="string" value="{0}"/></ParameterList>
  </ParameterList>
</ParameterList>
