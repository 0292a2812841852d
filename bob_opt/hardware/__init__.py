"""The servo layer: Dynamixel protocol 2.0, the XM430-W350 control table, the bus over
dynamixel-sdk and the emulated arm. Modules import dynamixel-sdk themselves."""
