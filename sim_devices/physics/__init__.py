"""The physics of one egg under the drill: its shape, the groove, burr contact, the flap."""
