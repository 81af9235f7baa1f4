<?xml version="1.0" encoding="UTF-8"?>
<fmiBuildDescription fmiVersion="3.0">
  <BuildConfiguration modelIdentifier="OrbitTruth">
    <SourceFileSet language="C99">
      <SourceFile name="orbit_core.c"/>
      <SourceFile name="atmosphere.c"/>
      <SourceFile name="ephemeris.c"/>
      <SourceFile name="gravity_table.c"/>
      <SourceFile name="integrator.c"/>
      <SourceFile name="orbit_instance.c"/>
      <SourceFile name="fmu_instance.c"/>
      <SourceFile name="fmi3_wrapper.c"/>
    </SourceFileSet>
  </BuildConfiguration>
</fmiBuildDescription>
