"""Emulated ODrive V3.5 boards (firmware fw-v0.5.4), split along the firmware's seams.

- :mod:`.firmware_config`: the configuration sections and the firmware's constants;
- :mod:`.controller`: ``controller.cpp`` ``Controller::update`` (the position / velocity
  cascade, the input filter, the overspeed check);
- :mod:`.plant`: what moves a rotor (:class:`~.plant.MotorPlant`, torque-driven, and the
  :class:`~.plant.AxisPlant` protocol of a physics simulator that runs its own cascade);
- :mod:`.axis_firmware`: one axis's state machine (requests, calibrations, closed loop);
- :mod:`.board`: :class:`~.board.EmulatedBoard`, the hardware with two axes;
- :mod:`.fibre`: the odrive 0.5.x object tree a ``find_any`` returns;
- :mod:`.discovery`: :class:`~.discovery.EmulatedRig`, boards plus a finder.

``doggo_hw.odrive_emulator`` re-exports the public names; its docstring lists each emulated
behaviour and the firmware function it follows.
"""
