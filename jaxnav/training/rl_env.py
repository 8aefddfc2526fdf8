"""The former home of the training environment, now :mod:`jaxnav.sim.environment` (the one environment that the
evaluation, PPO and ``jaxnav.make`` share). These names stay for code written against them."""

from jaxnav.sim.env import mask_logits as masked_logits  # noqa: F401
from jaxnav.sim.environment import (  # noqa: F401
    FIELD_DTYPES,
    Pool,
    RewardSettings,
    StepInfo,
    draw_problem,
    expert_moves,
    goal_distance,
    octile_steps,
    reward,
)
from jaxnav.sim.environment import EnvParams as TrainData  # noqa: F401
from jaxnav.sim.environment import NavState as Agent  # noqa: F401
from jaxnav.sim.environment import build_params as build_data  # noqa: F401
from jaxnav.sim.environment import observe_episode as observe_agent  # noqa: F401
from jaxnav.sim.environment import start_episode as start_agent  # noqa: F401
from jaxnav.sim.environment import step_episode as step_agent  # noqa: F401
