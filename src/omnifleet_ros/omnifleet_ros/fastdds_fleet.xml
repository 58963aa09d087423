<?xml version="1.0" encoding="UTF-8" ?>
<!-- The Fast DDS participant profile of an omnifleet deployment across machines (docs/network.md):
     FASTDDS_DEFAULT_PROFILES_FILE=<this file> in every process's environment.

     fastdds.type_propagation disabled: Fast DDS 3 sends each endpoint's type information with its
     discovery data and answers other participants' type-lookup requests on its reliable builtin
     TypeLookup writers. omnifleet's nodes know their message types by name (as with Fast DDS 2), so
     nothing needs them; but in a deployment of 4 robots joined in the network island, the fleet
     role's TypeLookup replies were 80 % of its frames while it discovered the robots (sniffed on its
     link: 6109 DATA and 6788 HEARTBEAT from writer 0x000301c3 in 5 s), the link's queue overflowed,
     and the fleet saw no robot's odometry within 60 s at load average 11-21. -->
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <participant profile_name="omnifleet_participant" is_default_profile="true">
      <rtps>
        <propertiesPolicy>
          <properties>
            <property>
              <name>fastdds.type_propagation</name>
              <value>disabled</value>
            </property>
          </properties>
        </propertiesPolicy>
      </rtps>
    </participant>
  </profiles>
</dds>
