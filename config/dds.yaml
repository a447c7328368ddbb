# The DDS network of the sessions (hvroc_ros.run.dds_profile; not a ROS parameter file).
# Simulated sessions bind every DDS socket to 127.0.0.1 (config/fastdds_loopback.xml). Sessions
# on the lab network (a real robot; or --discovery subnet) use config/fastdds_lab.xml on the
# interface named here; empty: they keep Fast DDS's defaults (every interface).
# $HVROC_DDS_INTERFACE overrides this value; an own FASTRTPS_DEFAULT_PROFILES_FILE overrides all.
lab_interface: ''                 # IPv4 address or interface name, e.g. 192.168.10.5 or enp3s0
