<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="OrbitTruth" instantiationToken="{8c4e810f-3df1-4d2a-9b3e-4f5a6b7c8d9e}"
  description="Truth orbit: EIGEN-6S gravity, drag, SRP, Sun/Moon, thrust; DOP853 integration"
  generationTool="fmu/tools/make_interface.py" variableNamingConvention="structured">
  <CoSimulation modelIdentifier="OrbitTruth" canHandleVariableCommunicationStepSize="true"
    canBeInstantiatedOnlyOncePerProcess="false" canGetAndSetFMUState="false"
    canSerializeFMUState="false" hasEventMode="false" providesIntermediateUpdate="false"/>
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
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous" description="Simulation time since the epoch" unit="s"/>
    <Float64 name="u" valueReference="1" causality="input" variability="continuous" description="Commanded thrust acceleration, ECI" unit="m/s2" start="0.0 0.0 0.0"><Dimension start="3"/></Float64>
    <Float64 name="density_scale" valueReference="2" causality="input" variability="continuous" description="Multiplier on the atmospheric density" start="1.0"/>
    <Float64 name="r" valueReference="3" causality="output" variability="continuous" description="Position, ECI" unit="m"><Dimension start="3"/></Float64>
    <Float64 name="v" valueReference="4" causality="output" variability="continuous" description="Velocity, ECI" unit="m/s"><Dimension start="3"/></Float64>
    <Float64 name="a_natural" valueReference="5" causality="output" variability="continuous" description="Total natural (non-thrust) acceleration, ECI" unit="m/s2"><Dimension start="3"/></Float64>
    <Float64 name="a_gravity" valueReference="6" causality="output" variability="continuous" description="Earth gravity acceleration (point mass + harmonics), ECI" unit="m/s2"><Dimension start="3"/></Float64>
    <Float64 name="a_drag" valueReference="7" causality="output" variability="continuous" description="Atmospheric drag acceleration, ECI" unit="m/s2"><Dimension start="3"/></Float64>
    <Float64 name="a_srp" valueReference="8" causality="output" variability="continuous" description="Solar radiation pressure acceleration, ECI" unit="m/s2"><Dimension start="3"/></Float64>
    <Float64 name="a_third_body" valueReference="9" causality="output" variability="continuous" description="Sun + Moon third-body acceleration, ECI" unit="m/s2"><Dimension start="3"/></Float64>
    <Float64 name="altitude" valueReference="10" causality="output" variability="continuous" description="Geodetic altitude over WGS-84" unit="m"/>
    <Float64 name="density" valueReference="11" causality="output" variability="continuous" description="Atmospheric density (after density_scale)" unit="kg/m3"/>
    <Float64 name="mass" valueReference="12" causality="output" variability="continuous" description="Spacecraft mass" unit="kg"/>
    <Float64 name="delta_v" valueReference="13" causality="output" variability="continuous" description="Integral of |u| dt" unit="m/s"/>
    <Float64 name="gravity_potential" valueReference="14" causality="output" variability="continuous" description="Gravity potential U (a_gravity = grad U) of the selected degree/order" unit="m2/s2"/>
    <Float64 name="mu" valueReference="15" causality="output" variability="constant" description="Gravitational parameter of the gravity model" unit="m3/s2" start="398600441500000.0"/>
    <Float64 name="equatorial_radius" valueReference="16" causality="output" variability="constant" description="Reference radius of the gravity model" unit="m" start="6378136.46"/>
    <Float64 name="j2" valueReference="17" causality="output" variability="constant" description="Unnormalised J2 = -sqrt(5) C20bar" start="0.0010826265227440867"/>
    <Float64 name="j3" valueReference="18" causality="output" variability="constant" description="Unnormalised J3 = -sqrt(7) C30bar" start="-2.5325431225136114e-06"/>
    <Float64 name="rotation_rate" valueReference="19" causality="output" variability="constant" description="Earth rotation rate about ECI z" unit="rad/s" start="7.292115e-05"/>
    <Float64 name="r0" valueReference="20" causality="parameter" variability="fixed" description="Initial position, ECI" unit="m" start="6778137.0 0.0 0.0"><Dimension start="3"/></Float64>
    <Float64 name="v0" valueReference="21" causality="parameter" variability="fixed" description="Initial velocity, ECI" unit="m/s" start="0.0 4763.30788679667 6009.798866927502"><Dimension start="3"/></Float64>
    <Float64 name="mass0" valueReference="22" causality="parameter" variability="fixed" description="Initial spacecraft mass" unit="kg" start="1000.0"/>
    <Float64 name="drag_coefficient" valueReference="23" causality="parameter" variability="fixed" description="Drag coefficient Cd" start="2.2"/>
    <Float64 name="drag_area" valueReference="24" causality="parameter" variability="fixed" description="Drag reference area" unit="m2" start="10.0"/>
    <Float64 name="reflectivity_coefficient" valueReference="25" causality="parameter" variability="fixed" description="SRP reflectivity coefficient Cr" start="1.3"/>
    <Float64 name="srp_area" valueReference="26" causality="parameter" variability="fixed" description="SRP cross-section area" unit="m2" start="10.0"/>
    <Float64 name="isp" valueReference="27" causality="parameter" variability="fixed" description="Specific impulse; 0 means no mass flow" unit="s" start="0.0"/>
    <Float64 name="epoch_jd" valueReference="28" causality="parameter" variability="fixed" description="Epoch of time = 0 as a Julian date (UT1, UTC and TT not distinguished); 2451545.0 = J2000.0" start="2451545.0"/>
    <Float64 name="rtol" valueReference="29" causality="parameter" variability="fixed" description="Relative tolerance of the DOP853 integrator" start="1e-10"/>
    <Float64 name="atol" valueReference="30" causality="parameter" variability="fixed" description="Absolute tolerance of the DOP853 integrator (SI units of each state)" start="1e-06"/>
    <Float64 name="min_altitude" valueReference="31" causality="parameter" variability="fixed" description="Re-entry floor: doStep fails below this geodetic altitude" unit="m" start="80000.0"/>
    <Float64 name="harris_priester_exponent" valueReference="32" causality="parameter" variability="fixed" description="Harris-Priester bulge exponent n (2 low inclination ... 6 polar)" start="4.0"/>
    <Boolean name="enable_drag" valueReference="33" causality="parameter" variability="fixed" description="Atmospheric drag on" start="true"/>
    <Boolean name="enable_srp" valueReference="34" causality="parameter" variability="fixed" description="Solar radiation pressure on" start="true"/>
    <Boolean name="enable_third_body" valueReference="35" causality="parameter" variability="fixed" description="Sun and Moon point masses on" start="true"/>
    <Int32 name="gravity_degree" valueReference="36" causality="parameter" variability="fixed" description="Spherical-harmonic degree (0 = point mass)" start="8"/>
    <Int32 name="gravity_order" valueReference="37" causality="parameter" variability="fixed" description="Spherical-harmonic order (&lt;= degree)" start="8"/>
    <Int32 name="density_model" valueReference="38" causality="parameter" variability="fixed" description="1 = piecewise exponential (Vallado 8-4), 2 = Harris-Priester" start="1"/>
    <Int32 name="shadow_model" valueReference="39" causality="parameter" variability="fixed" description="0 = no shadow, 1 = cylindrical, 2 = conical" start="2"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="3"/>
    <Output valueReference="4"/>
    <Output valueReference="5"/>
    <Output valueReference="6"/>
    <Output valueReference="7"/>
    <Output valueReference="8"/>
    <Output valueReference="9"/>
    <Output valueReference="10"/>
    <Output valueReference="11"/>
    <Output valueReference="12"/>
    <Output valueReference="13"/>
    <Output valueReference="14"/>
    <Output valueReference="15"/>
    <Output valueReference="16"/>
    <Output valueReference="17"/>
    <Output valueReference="18"/>
    <Output valueReference="19"/>
    <InitialUnknown valueReference="3"/>
    <InitialUnknown valueReference="4"/>
    <InitialUnknown valueReference="5"/>
    <InitialUnknown valueReference="6"/>
    <InitialUnknown valueReference="7"/>
    <InitialUnknown valueReference="8"/>
    <InitialUnknown valueReference="9"/>
    <InitialUnknown valueReference="10"/>
    <InitialUnknown valueReference="11"/>
    <InitialUnknown valueReference="12"/>
    <InitialUnknown valueReference="13"/>
    <InitialUnknown valueReference="14"/>
  </ModelStructure>
</fmiModelDescription>
