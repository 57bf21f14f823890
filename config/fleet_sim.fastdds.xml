<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile that fleet_sim loads unless FASTRTPS_DEFAULT_PROFILES_FILE is set
  (nodes/fleet_sim.py): every endpoint starts with room for one sample of history
  instead of Fast DDS's 100, and grows up to its QoS depth as needed. A fleet has
  about ten endpoints per vehicle; this keeps about 0.2 MB per vehicle unallocated.
  Only the initial allocation changes: the ROS QoS (depth, reliability, durability)
  is applied over it as usual.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="quad_attitude_sim fleet writer" is_default_profile="true">
    <topic>
      <resourceLimitsQos>
        <allocated_samples>1</allocated_samples>
      </resourceLimitsQos>
    </topic>
  </data_writer>
  <data_reader profile_name="quad_attitude_sim fleet reader" is_default_profile="true">
    <topic>
      <resourceLimitsQos>
        <allocated_samples>1</allocated_samples>
      </resourceLimitsQos>
    </topic>
  </data_reader>
</profiles>
