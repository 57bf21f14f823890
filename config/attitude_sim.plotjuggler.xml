<?xml version='1.0' encoding='UTF-8'?>
<!-- PlotJuggler layout for attitude_sim: the body rates (rad/s) and the applied torque
     (N m). Load it with File > Load layout, live (ROS 2 Topic Subscriber) or over a bag
     (out/demo/demo.mcap). Curves name absolute topics; a namespaced vehicle needs its
     prefix. -->
<root>
 <tabbed_widget name="Main Window" parent="main_window">
  <Tab tab_name="attitude_sim" containers="1">
   <Container>
    <DockSplitter orientation="-" sizes="0.5;0.5" count="2">
     <DockArea name="angular_velocity (rad/s)">
      <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
       <range left="0" right="10" bottom="-30" top="30"/>
       <limitY/>
       <curve name="/angular_velocity/vector/x" color="#1f77b4"/>
       <curve name="/angular_velocity/vector/y" color="#d62728"/>
       <curve name="/angular_velocity/vector/z" color="#2ca02c"/>
      </plot>
     </DockArea>
     <DockArea name="applied_torque (N m)">
      <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
       <range left="0" right="10" bottom="-0.1" top="0.1"/>
       <limitY/>
       <curve name="/applied_torque/vector/x" color="#1f77b4"/>
       <curve name="/applied_torque/vector/y" color="#d62728"/>
       <curve name="/applied_torque/vector/z" color="#2ca02c"/>
      </plot>
     </DockArea>
    </DockSplitter>
   </Container>
  </Tab>
  <currentTabIndex index="0"/>
 </tabbed_widget>
 <use_relative_time_offset enabled="1"/>
</root>
