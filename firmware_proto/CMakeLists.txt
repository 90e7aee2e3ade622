# firmware_proto: the sensor-node protocol (spec, C99 library, reference node logic, test vectors).
# Placeholder until the force-chain issue fills it in.
