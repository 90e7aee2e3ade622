"""The devices at the rig boundary: the sim arm, the force chain (load cell, ADS1115, CAN node,
UART link, the firmware in QEMU) and the joint-space robot behind the arm bridge."""
