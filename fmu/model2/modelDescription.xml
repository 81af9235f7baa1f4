<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="OrbitTruth" guid="{8c4e810f-3df1-4d2a-9b3e-4f5a6b7c8d9e}"
  description="Truth orbit: EIGEN-6S gravity, drag, SRP, Sun/Moon, thrust; DOP853 integration"
  generationTool="fmu/tools/make_interface.py" variableNamingConvention="structured"
  numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="OrbitTruth" canHandleVariableCommunicationStepSize="true"
    canBeInstantiatedOnlyOncePerProcess="false" canGetAndSetFMUstate="false"
    canSerializeFMUstate="false">
    <SourceFiles>
      <File name="orbit_core.c"/>
      <File name="atmosphere.c"/>
      <File name="ephemeris.c"/>
      <File name="gravity_table.c"/>
      <File name="integrator.c"/>
      <File name="orbit_instance.c"/>
      <File name="fmu_instance.c"/>
      <File name="fmi2_wrapper.c"/>
    </SourceFiles>
  </CoSimulation>
  <UnitDefinitions>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="m/s"><BaseUnit m="1" s="-1"/></Unit>
    <Unit name="m/s2"><BaseUnit m="1" s="-2"/></Unit>
    <Unit name="kg"><BaseUnit kg="1"/></Unit>
    <Unit name="s"><BaseUnit s="1"/></Unit>
    <Unit name="kg/m3"><BaseUnit kg="1" m="-3"/></Unit>
    <Unit name="m2"><BaseUnit m="2"/></Unit>
    <Unit name="m2/s2"><BaseUnit m="2" s="-2"/></Unit>
    <Unit name="m3/s2"><BaseUnit m="3" s="-2"/></Unit>
    <Unit name="rad/s"><BaseUnit rad="1" s="-1"/></Unit>
  </UnitDefinitions>
  <LogCategories>
    <Category name="logStatusError" description="Failed steps and bad states"/>
  </LogCategories>
  <DefaultExperiment startTime="0" stopTime="5400" stepSize="60"/>
  <ModelVariables>
    <ScalarVariable name="u[1]" valueReference="10" causality="input" variability="continuous" description="Commanded thrust acceleration, ECI">
      <Real unit="m/s2" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="u[2]" valueReference="11" causality="input" variability="continuous" description="Commanded thrust acceleration, ECI">
      <Real unit="m/s2" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="u[3]" valueReference="12" causality="input" variability="continuous" description="Commanded thrust acceleration, ECI">
      <Real unit="m/s2" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="density_scale" valueReference="20" causality="input" variability="continuous" description="Multiplier on the atmospheric density">
      <Real start="1.0"/>
    </ScalarVariable>
    <ScalarVariable name="r[1]" valueReference="30" causality="output" variability="continuous" description="Position, ECI">
      <Real unit="m"/>
    </ScalarVariable>
    <ScalarVariable name="r[2]" valueReference="31" causality="output" variability="continuous" description="Position, ECI">
      <Real unit="m"/>
    </ScalarVariable>
    <ScalarVariable name="r[3]" valueReference="32" causality="output" variability="continuous" description="Position, ECI">
      <Real unit="m"/>
    </ScalarVariable>
    <ScalarVariable name="v[1]" valueReference="40" causality="output" variability="continuous" description="Velocity, ECI">
      <Real unit="m/s"/>
    </ScalarVariable>
    <ScalarVariable name="v[2]" valueReference="41" causality="output" variability="continuous" description="Velocity, ECI">
      <Real unit="m/s"/>
    </ScalarVariable>
    <ScalarVariable name="v[3]" valueReference="42" causality="output" variability="continuous" description="Velocity, ECI">
      <Real unit="m/s"/>
    </ScalarVariable>
    <ScalarVariable name="a_natural[1]" valueReference="50" causality="output" variability="continuous" description="Total natural (non-thrust) acceleration, ECI">
      <Real unit="m/s2"/>
    </ScalarVariable>
    <ScalarVariable name="a_natural[2]" valueReference="51" causality="output" variability="continuous" description="Total natural (non-thrust) acceleration, ECI">
      <Real unit="m/s2"/>
    </ScalarVariable>
    <ScalarVariable name="a_natural[3]" valueReference="52" causality="output" variability="continuous" description="Total natural (non-thrust) acceleration, ECI">
      <Real unit="m/s2"/>
    </ScalarVariable>
    <ScalarVariable name="a_gravity[1]" valueReference="60" causality="output" variability="continuous" description="Earth gravity acceleration (point mass + harmonics), ECI">
      <Real unit="m/s2"/>
    </ScalarVariable>
    <ScalarVariable name="a_gravity[2]" valueReference="61" causality="output" variability="continuous" description="Earth gravity acceleration (point mass + harmonics), ECI">
      <Real unit="m/s2"/>
    </ScalarVariable>
    <ScalarVariable name="a_gravity[3]" valueReference="62" causality="output" variability="continuous" description="Earth gravity acceleration (point mass + harmonics), ECI">
      <Real unit="m/s2"/>
    </ScalarVariable>
    <ScalarVariable name="a_drag[1]" valueReference="70" causality="output" variability="continuous" description="Atmospheric drag acceleration, ECI">
      <Real unit="m/s2"/>
    </ScalarVariable>
    <ScalarVariable name="a_drag[2]" valueReference="71" causality="output" variability="continuous" description="Atmospheric drag acceleration, ECI">
      <Real unit="m/s2"/>
    </ScalarVariable>
    <ScalarVariable name="a_drag[3]" valueReference="72" causality="output" variability="continuous" description="Atmospheric drag acceleration, ECI">
      <Real unit="m/s2"/>
    </ScalarVariable>
    <ScalarVariable name="a_srp[1]" valueReference="80" causality="output" variability="continuous" description="Solar radiation pressure acceleration, ECI">
      <Real unit="m/s2"/>
    </ScalarVariable>
    <ScalarVariable name="a_srp[2]" valueReference="81" causality="output" variability="continuous" description="Solar radiation pressure acceleration, ECI">
      <Real unit="m/s2"/>
    </ScalarVariable>
    <ScalarVariable name="a_srp[3]" valueReference="82" causality="output" variability="continuous" description="Solar radiation pressure acceleration, ECI">
      <Real unit="m/s2"/>
    </ScalarVariable>
    <ScalarVariable name="a_third_body[1]" valueReference="90" causality="output" variability="continuous" description="Sun + Moon third-body acceleration, ECI">
      <Real unit="m/s2"/>
    </ScalarVariable>
    <ScalarVariable name="a_third_body[2]" valueReference="91" causality="output" variability="continuous" description="Sun + Moon third-body acceleration, ECI">
      <Real unit="m/s2"/>
    </ScalarVariable>
    <ScalarVariable name="a_third_body[3]" valueReference="92" causality="output" variability="continuous" description="Sun + Moon third-body acceleration, ECI">
      <Real unit="m/s2"/>
    </ScalarVariable>
    <ScalarVariable name="altitude" valueReference="100" causality="output" variability="continuous" description="Geodetic altitude over WGS-84">
      <Real unit="m"/>
    </ScalarVariable>
    <ScalarVariable name="density" valueReference="110" causality="output" variability="continuous" description="Atmospheric density (after density_scale)">
      <Real unit="kg/m3"/>
    </ScalarVariable>
    <ScalarVariable name="mass" valueReference="120" causality="output" variability="continuous" description="Spacecraft mass">
      <Real unit="kg"/>
    </ScalarVariable>
    <ScalarVariable name="delta_v" valueReference="130" causality="output" variability="continuous" description="Integral of |u| dt">
      <Real unit="m/s"/>
    </ScalarVariable>
    <ScalarVariable name="gravity_potential" valueReference="140" causality="output" variability="continuous" description="Gravity potential U (a_gravity = grad U) of the selected degree/order">
      <Real unit="m2/s2"/>
    </ScalarVariable>
    <ScalarVariable name="mu" valueReference="150" causality="output" variability="constant" description="Gravitational parameter of the gravity model">
      <Real unit="m3/s2" start="398600441500000.0"/>
    </ScalarVariable>
    <ScalarVariable name="equatorial_radius" valueReference="160" causality="output" variability="constant" description="Reference radius of the gravity model">
      <Real unit="m" start="6378136.46"/>
    </ScalarVariable>
    <ScalarVariable name="j2" valueReference="170" causality="output" variability="constant" description="Unnormalised J2 = -sqrt(5) C20bar">
      <Real start="0.0010826265227440867"/>
    </ScalarVariable>
    <ScalarVariable name="j3" valueReference="180" causality="output" variability="constant" description="Unnormalised J3 = -sqrt(7) C30bar">
      <Real start="-2.5325431225136114e-06"/>
    </ScalarVariable>
    <ScalarVariable name="rotation_rate" valueReference="190" causality="output" variability="constant" description="Earth rotation rate about ECI z">
      <Real unit="rad/s" start="7.292115e-05"/>
    </ScalarVariable>
    <ScalarVariable name="r0[1]" valueReference="200" causality="parameter" variability="fixed" description="Initial position, ECI">
      <Real unit="m" start="6778137.0"/>
    </ScalarVariable>
    <ScalarVariable name="r0[2]" valueReference="201" causality="parameter" variability="fixed" description="Initial position, ECI">
      <Real unit="m" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="r0[3]" valueReference="202" causality="parameter" variability="fixed" description="Initial position, ECI">
      <Real unit="m" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="v0[1]" valueReference="210" causality="parameter" variability="fixed" description="Initial velocity, ECI">
      <Real unit="m/s" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="v0[2]" valueReference="211" causality="parameter" variability="fixed" description="Initial velocity, ECI">
      <Real unit="m/s" start="4763.30788679667"/>
    </ScalarVariable>
    <ScalarVariable name="v0[3]" valueReference="212" causality="parameter" variability="fixed" description="Initial velocity, ECI">
      <Real unit="m/s" start="6009.798866927502"/>
    </ScalarVariable>
    <ScalarVariable name="mass0" valueReference="220" causality="parameter" variability="fixed" description="Initial spacecraft mass">
      <Real unit="kg" start="1000.0"/>
    </ScalarVariable>
    <ScalarVariable name="drag_coefficient" valueReference="230" causality="parameter" variability="fixed" description="Drag coefficient Cd">
      <Real start="2.2"/>
    </ScalarVariable>
    <ScalarVariable name="drag_area" valueReference="240" causality="parameter" variability="fixed" description="Drag reference area">
      <Real unit="m2" start="10.0"/>
    </ScalarVariable>
    <ScalarVariable name="reflectivity_coefficient" valueReference="250" causality="parameter" variability="fixed" description="SRP reflectivity coefficient Cr">
      <Real start="1.3"/>
    </ScalarVariable>
    <ScalarVariable name="srp_area" valueReference="260" causality="parameter" variability="fixed" description="SRP cross-section area">
      <Real unit="m2" start="10.0"/>
    </ScalarVariable>
    <ScalarVariable name="isp" valueReference="270" causality="parameter" variability="fixed" description="Specific impulse; 0 means no mass flow">
      <Real unit="s" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="epoch_jd" valueReference="280" causality="parameter" variability="fixed" description="Epoch of time = 0 as a Julian date (UT1, UTC and TT not distinguished); 2451545.0 = J2000.0">
      <Real start="2451545.0"/>
    </ScalarVariable>
    <ScalarVariable name="rtol" valueReference="290" causality="parameter" variability="fixed" description="Relative tolerance of the DOP853 integrator">
      <Real start="1e-10"/>
    </ScalarVariable>
    <ScalarVariable name="atol" valueReference="300" causality="parameter" variability="fixed" description="Absolute tolerance of the DOP853 integrator (SI units of each state)">
      <Real start="1e-06"/>
    </ScalarVariable>
    <ScalarVariable name="min_altitude" valueReference="310" causality="parameter" variability="fixed" description="Re-entry floor: doStep fails below this geodetic altitude">
      <Real unit="m" start="80000.0"/>
    </ScalarVariable>
    <ScalarVariable name="harris_priester_exponent" valueReference="320" causality="parameter" variability="fixed" description="Harris-Priester bulge exponent n (2 low inclination ... 6 polar)">
      <Real start="4.0"/>
    </ScalarVariable>
    <ScalarVariable name="enable_drag" valueReference="330" causality="parameter" variability="fixed" description="Atmospheric drag on">
      <Boolean start="true"/>
    </ScalarVariable>
    <ScalarVariable name="enable_srp" valueReference="340" causality="parameter" variability="fixed" description="Solar radiation pressure on">
      <Boolean start="true"/>
    </ScalarVariable>
    <ScalarVariable name="enable_third_body" valueReference="350" causality="parameter" variability="fixed" description="Sun and Moon point masses on">
      <Boolean start="true"/>
    </ScalarVariable>
    <ScalarVariable name="gravity_degree" valueReference="360" causality="parameter" variability="fixed" description="Spherical-harmonic degree (0 = point mass)">
      <Integer start="8"/>
    </ScalarVariable>
    <ScalarVariable name="gravity_order" valueReference="370" causality="parameter" variability="fixed" description="Spherical-harmonic order (&lt;= degree)">
      <Integer start="8"/>
    </ScalarVariable>
    <ScalarVariable name="density_model" valueReference="380" causality="parameter" variability="fixed" description="1 = piecewise exponential (Vallado 8-4), 2 = Harris-Priester">
      <Integer start="1"/>
    </ScalarVariable>
    <ScalarVariable name="shadow_model" valueReference="390" causality="parameter" variability="fixed" description="0 = no shadow, 1 = cylindrical, 2 = conical">
      <Integer start="2"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="5"/>
      <Unknown index="6"/>
      <Unknown index="7"/>
      <Unknown index="8"/>
      <Unknown index="9"/>
      <Unknown index="10"/>
      <Unknown index="11"/>
      <Unknown index="12"/>
      <Unknown index="13"/>
      <Unknown index="14"/>
      <Unknown index="15"/>
      <Unknown index="16"/>
      <Unknown index="17"/>
      <Unknown index="18"/>
      <Unknown index="19"/>
      <Unknown index="20"/>
      <Unknown index="21"/>
      <Unknown index="22"/>
      <Unknown index="23"/>
      <Unknown index="24"/>
      <Unknown index="25"/>
      <Unknown index="26"/>
      <Unknown index="27"/>
      <Unknown index="28"/>
      <Unknown index="29"/>
      <Unknown index="30"/>
      <Unknown index="31"/>
      <Unknown index="32"/>
      <Unknown index="33"/>
      <Unknown index="34"/>
      <Unknown index="35"/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="5"/>
      <Unknown index="6"/>
      <Unknown index="7"/>
      <Unknown index="8"/>
      <Unknown index="9"/>
      <Unknown index="10"/>
      <Unknown index="11"/>
      <Unknown index="12"/>
      <Unknown index="13"/>
      <Unknown index="14"/>
      <Unknown index="15"/>
      <Unknown index="16"/>
      <Unknown index="17"/>
      <Unknown index="18"/>
      <Unknown index="19"/>
      <Unknown index="20"/>
      <Unknown index="21"/>
      <Unknown index="22"/>
      <Unknown index="23"/>
      <Unknown index="24"/>
      <Unknown index="25"/>
      <Unknown index="26"/>
      <Unknown index="27"/>
      <Unknown index="28"/>
      <Unknown index="29"/>
      <Unknown index="30"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
