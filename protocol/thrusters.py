"""ArduSub's thruster frames (libraries/AP_Motors/AP_Motors6DOF.cpp, ``setup_motors``), in one place
for the simulator's physics (sim.hydro) and the estimator's thrust model
(services.estimator.thrust_model). Standard library only."""

from __future__ import annotations

#: Mixing factors of one motor: (roll, pitch, yaw, throttle, forward, lateral).
Factors = tuple[float, float, float, float, float, float]

#: SUB_FRAME_VECTORED, motors 1..6 (``add_motor_raw_6dof``; SITL's SIM_Submarine.cpp
#: ``vectored_thrusters`` is the same table). A thruster's body force direction (forward, lateral,
#: down) is (forward, lateral, -throttle).
VECTORED_FACTORS: tuple[Factors, ...] = (
    (0.0, 0.0, 1.0, 0.0, -1.0, 1.0),
    (0.0, 0.0, -1.0, 0.0, -1.0, -1.0),
    (0.0, 0.0, -1.0, 0.0, 1.0, 1.0),
    (0.0, 0.0, 1.0, 0.0, 1.0, -1.0),
    (1.0, 0.0, 0.0, -1.0, 0.0, 0.0),
    (-1.0, 0.0, 0.0, -1.0, 0.0, 0.0),
)
