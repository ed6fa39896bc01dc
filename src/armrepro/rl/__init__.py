"""stable-baselines3 glue: the only package of armrepro that imports stable-baselines3.

``build_model(cfg, env, seed)`` maps a :class:`armrepro.config.Config` onto SB3 with the settings of
stable-baselines 2.10 (docs/algorithms.md); ``make_vec_env(cfg)`` builds the training env;
``load_model(path, env, cfg)`` rebuilds a saved model from its config and reads only its weights.
"""

from armrepro.rl.algos import ALGOS, SB2DDPG, SB2TD3, RandomExplorationMixin, SplitLRMixin
from armrepro.rl.build import build_model, load_model, make_vec_env, model_kwargs
from armrepro.rl.her import PenaltyHerReplayBuffer, SB2HerReplayBuffer
from armrepro.rl.policies import ClippedCombinedExtractor, SB2DDPGCritic, SB2DDPGPolicy, tf_init

__all__ = [
    "ALGOS", "ClippedCombinedExtractor", "PenaltyHerReplayBuffer", "RandomExplorationMixin", "SB2DDPG",
    "SB2DDPGCritic", "SB2DDPGPolicy", "SB2HerReplayBuffer", "SB2TD3", "SplitLRMixin", "build_model",
    "load_model", "make_vec_env", "model_kwargs", "tf_init",
]
