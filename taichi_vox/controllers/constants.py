"""Names and sizes shared by every controller user, with no heavy imports (the CLI reads them).

`controllers`, `evo`, `analysis`, the CLI and the kernel (`kernels.controllers`,
`kernels.layout`) import these.
"""
CONTROLLER_NAMES = ("fixed", "modular", "global")
LEARNABLE_CONTROLLERS = ("modular", "global")  # the ones with a network to optimise
PPO_CONTROLLER = "ppo"  # `tvox evolve` only: every new body's controller trained by PPO (`learn.codesign`)
EVOLVE_CONTROLLERS = (*CONTROLLER_NAMES, PPO_CONTROLLER)  # what `tvox evolve --controller` accepts
N_FEATURES = 8  # per cell: one-hot material (5), volume, vx, vy
N_HIDDEN = 32
OFFSET_SHIFT = 0.4  # research output: sigmoid(out) - 0.4, fixed: s - 0.4
MIN_MULTIPLIER, MAX_MULTIPLIER = 0.6, 1.6  # target length multipliers (EvoGym action limits)
DECISION_PERIOD = 5  # env steps a controller's decision is held (protocol: action skip 5)
