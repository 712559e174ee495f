<?xml version="1.0" encoding="UTF-8"?>
<!-- Fast DDS profile of the omni-ddpg node processes (omni_msgs_util.node_tools.
     bound_middleware_memory, with RMW_FASTRTPS_USE_QOS_FROM_XML=1): readers and writers
     free a sample's buffer when they release it (DYNAMIC) instead of keeping every buffer
     of the pool at the largest size it ever held (rmw_fastrtps's default,
     PREALLOCATED_WITH_REALLOC), so a flood of large messages cannot grow a node's memory
     for good. Data sharing stays off, as rmw_fastrtps sets it. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_reader profile_name="omni_reader" is_default_profile="true">
    <historyMemoryPolicy>DYNAMIC</historyMemoryPolicy>
    <qos>
      <data_sharing>
        <kind>OFF</kind>
      </data_sharing>
    </qos>
  </data_reader>
  <data_writer profile_name="omni_writer" is_default_profile="true">
    <historyMemoryPolicy>DYNAMIC</historyMemoryPolicy>
    <qos>
      <data_sharing>
        <kind>OFF</kind>
      </data_sharing>
    </qos>
  </data_writer>
</profiles>
