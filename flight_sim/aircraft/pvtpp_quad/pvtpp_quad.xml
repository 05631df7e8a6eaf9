<?xml version="1.0"?>
<!-- Project-owned quad-X multirotor for flight_sim: thrust of each rotor and the net rotor yaw
     torque are external reactions written from Python every physics step (flight_sim.dynamics).
     The layout and units are documented in
     docs/flight_sim.md. Structural frame: x aft, y right, z up. -->
<fdm_config name="pvtpp_quad" version="2.0" release="BETA">
  <fileheader>
    <author> pvtpp-companion </author>
    <description> 1.5 kg quad-X (450 mm class) driven by external_reactions </description>
  </fileheader>
  <metrics>
    <wingarea unit="M2"> 0.05 </wingarea>
    <wingspan unit="M"> 0.45 </wingspan>
    <chord unit="M"> 0.11 </chord>
    <location name="AERORP" unit="M"> <x> 0.0 </x> <y> 0.0 </y> <z> 0.0 </z> </location>
    <location name="EYEPOINT" unit="M"> <x> 0.0 </x> <y> 0.0 </y> <z> 0.0 </z> </location>
    <location name="VRP" unit="M"> <x> 0.0 </x> <y> 0.0 </y> <z> 0.0 </z> </location>
  </metrics>
  <mass_balance>
    <ixx unit="KG*M2"> 0.0290 </ixx>
    <iyy unit="KG*M2"> 0.0290 </iyy>
    <izz unit="KG*M2"> 0.0550 </izz>
    <emptywt unit="KG"> 1.5 </emptywt>
    <location name="CG" unit="M"> <x> 0.0 </x> <y> 0.0 </y> <z> 0.0 </z> </location>
  </mass_balance>
  <ground_reactions>
    <contact type="STRUCTURE" name="leg1">
      <location unit="M"> <x> 0.12 </x> <y> 0.12 </y> <z> -0.10 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="N/M"> 2000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 150 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="leg2">
      <location unit="M"> <x> 0.12 </x> <y> -0.12 </y> <z> -0.10 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="N/M"> 2000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 150 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="leg3">
      <location unit="M"> <x> -0.12 </x> <y> 0.12 </y> <z> -0.10 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="N/M"> 2000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 150 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="leg4">
      <location unit="M"> <x> -0.12 </x> <y> -0.12 </y> <z> -0.10 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="N/M"> 2000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 150 </damping_coeff>
    </contact>
  </ground_reactions>
  <propulsion/>
  <external_reactions>
    <force name="rotor1" frame="BODY" unit="LBS">
      <location unit="M"> <x> -0.15910 </x> <y> 0.15910 </y> <z> 0.0 </z> </location>
      <direction> <x> 0.0 </x> <y> 0.0 </y> <z> -1.0 </z> </direction>
    </force>
    <force name="rotor2" frame="BODY" unit="LBS">
      <location unit="M"> <x> 0.15910 </x> <y> -0.15910 </y> <z> 0.0 </z> </location>
      <direction> <x> 0.0 </x> <y> 0.0 </y> <z> -1.0 </z> </direction>
    </force>
    <force name="rotor3" frame="BODY" unit="LBS">
      <location unit="M"> <x> -0.15910 </x> <y> -0.15910 </y> <z> 0.0 </z> </location>
      <direction> <x> 0.0 </x> <y> 0.0 </y> <z> -1.0 </z> </direction>
    </force>
    <force name="rotor4" frame="BODY" unit="LBS">
      <location unit="M"> <x> 0.15910 </x> <y> 0.15910 </y> <z> 0.0 </z> </location>
      <direction> <x> 0.0 </x> <y> 0.0 </y> <z> -1.0 </z> </direction>
    </force>
    <moment name="yaw" frame="BODY" unit="LBSFT">
      <direction> <x> 0.0 </x> <y> 0.0 </y> <z> 1.0 </z> </direction>
    </moment>
  </external_reactions>
  <aerodynamics>
    <!-- Parasitic drag of frame + payload: CdA = 0.05 m^2 (wingarea x CD = 1.0). -->
    <axis name="DRAG">
      <function name="aero/force/drag_basic">
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <value> 1.0 </value>
        </product>
      </function>
    </axis>
  </aerodynamics>
</fdm_config>
