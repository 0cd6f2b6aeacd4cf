"""The machine: the MJCF loader with its payload and boom kinematics (``multibody``), the
coupled plant of MuJoCo and the hydraulic circuit (``plant``), many machines in one model
(``fleet``)."""
