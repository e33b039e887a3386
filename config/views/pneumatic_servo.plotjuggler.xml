<?xml version="1.0" encoding="UTF-8"?>
<root>
 <tabbed_widget name="Main Window" parent="main_window">
  <Tab tab_name="pneumatic_servo" containers="1">
   <Container>
    <DockSplitter orientation="-" count="5" sizes="0.200000;0.200000;0.200000;0.200000;0.200000">
     <DockArea name="Position: measured, reference, true [m]">
      <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
       <range left="0" right="1" bottom="0" top="1"/>
       <limitY/>
       <curve name="/pneumatic_servo/sample/interface_values[0]/values[0]" color="#1f77b4"/>
       <curve name="/pneumatic_servo/reference/interface_values[0]/values[0]" color="#d62728"/>
       <curve name="/pneumatic_servo/truth/interface_values[0]/values[0]" color="#2ca02c"/>
      </plot>
     </DockArea>
     <DockArea name="Pressures (absolute) [Pa]">
      <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
       <range left="0" right="1" bottom="0" top="1"/>
       <limitY/>
       <curve name="/pneumatic_servo/sample/interface_values[1]/values[0]" color="#1f77b4"/>
       <curve name="/pneumatic_servo/sample/interface_values[2]/values[0]" color="#d62728"/>
       <curve name="/pneumatic_servo/sample/interface_values[3]/values[0]" color="#2ca02c"/>
      </plot>
     </DockArea>
     <DockArea name="Valve commands and true spool states [0..1]">
      <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
       <range left="0" right="1" bottom="0" top="1"/>
       <limitY/>
       <curve name="/pneumatic_servo/valve_command/interface_values[0]/values[0]" color="#1f77b4"/>
       <curve name="/pneumatic_servo/valve_command/interface_values[1]/values[0]" color="#d62728"/>
       <curve name="/pneumatic_servo/valve_command/interface_values[2]/values[0]" color="#2ca02c"/>
       <curve name="/pneumatic_servo/valve_command/interface_values[3]/values[0]" color="#ff7f0e"/>
       <curve name="/pneumatic_servo/truth/interface_values[3]/values[0]" color="#9467bd"/>
       <curve name="/pneumatic_servo/truth/interface_values[4]/values[0]" color="#8c564b"/>
       <curve name="/pneumatic_servo/truth/interface_values[5]/values[0]" color="#e377c2"/>
       <curve name="/pneumatic_servo/truth/interface_values[6]/values[0]" color="#7f7f7f"/>
      </plot>
     </DockArea>
     <DockArea name="Velocity: reference, true [m/s]">
      <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
       <range left="0" right="1" bottom="0" top="1"/>
       <limitY/>
       <curve name="/pneumatic_servo/reference/interface_values[0]/values[1]" color="#1f77b4"/>
       <curve name="/pneumatic_servo/truth/interface_values[0]/values[1]" color="#d62728"/>
      </plot>
     </DockArea>
     <DockArea name="Controller internals (names: the controller_state message) [SI]">
      <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
       <range left="0" right="1" bottom="0" top="1"/>
       <limitY/>
       <curve name="/pneumatic_servo/controller_state/interface_values[0]/values[0]" color="#1f77b4"/>
       <curve name="/pneumatic_servo/controller_state/interface_values[0]/values[1]" color="#d62728"/>
       <curve name="/pneumatic_servo/controller_state/interface_values[0]/values[2]" color="#2ca02c"/>
       <curve name="/pneumatic_servo/controller_state/interface_values[0]/values[3]" color="#ff7f0e"/>
      </plot>
     </DockArea>
    </DockSplitter>
   </Container>
  </Tab>
  <currentTabIndex index="0"/>
 </tabbed_widget>
 <use_relative_time_offset enabled="1"/>
 <Plugins>
  <plugin ID="ROS2 Topic Subscriber">
   <use_header_stamp value="true"/>
   <selected_topics>
    <topic name="/pneumatic_servo/sample"/>
    <topic name="/pneumatic_servo/valve_command"/>
    <topic name="/pneumatic_servo/reference"/>
    <topic name="/pneumatic_servo/controller_state"/>
    <topic name="/pneumatic_servo/truth"/>
    <topic name="/pneumatic_servo/trajectory"/>
    <topic name="/pneumatic_servo/metrics"/>
    <topic name="/clock"/>
   </selected_topics>
  </plugin>
  <plugin ID="DataLoad ROS2 bags">
   <use_header_stamp value="true"/>
   <selected_topics>
    <topic name="/pneumatic_servo/sample"/>
    <topic name="/pneumatic_servo/valve_command"/>
    <topic name="/pneumatic_servo/reference"/>
    <topic name="/pneumatic_servo/controller_state"/>
    <topic name="/pneumatic_servo/truth"/>
    <topic name="/pneumatic_servo/trajectory"/>
    <topic name="/pneumatic_servo/metrics"/>
    <topic name="/clock"/>
   </selected_topics>
  </plugin>
 </Plugins>
</root>
