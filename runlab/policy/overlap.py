"""PPO with the update of one batch overlapped with the collection of the next.

rsl_rl's runner collects a batch, then updates on it while the sampler waits. On a CPU the two
share the cores unevenly: the physics runs on every core, the environment's and the policy's small
torch ops on one, the update on what is left. Here a learner thread updates on batch k while the
main thread collects batch k + 1 with a copy of the policy as it was before that update, so the
cores stay busy. The price is one update of policy lag: batch k + 1 is sampled by the policy of
update k - 1 and learned from by the policy of update k. PPO's importance ratio uses the log
probabilities recorded while sampling, so the objective stays correct; only the clip region and
the adaptive learning rate see the extra distance (docs/experiments/2026-12-25-cheap-samples.md
measures learning per sample against the synchronous runner).

Iterations where the caller will checkpoint (``drain_due``) learn their own batch before the
callbacks run, so every checkpoint holds no pending batch and resuming from it continues exactly
as the run that never stopped. The sampler draws its actions from a generator of its own, seeded
from torch's global one at the start and after every drained update; the learner's forward pass
also samples (and discards) actions from the global generator, which nothing else draws from
meanwhile, so a run is deterministic whatever the threads' timing.
"""

from __future__ import annotations

import contextlib
import copy
import time
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any

import torch
from rsl_rl.modules.distribution import GaussianDistribution
from rsl_rl.storage import RolloutStorage
from rsl_rl.utils import find_nonfinite, raise_if_nonfinite


class OverlapError(ValueError):
    pass


def _sampler(alg, generator: torch.Generator) -> Any:
    """A shallow copy of the PPO object that acts with its own copies of actor and critic, draws
    its actions from ``generator`` and fills its own rollout storage; ``alg`` itself keeps the
    optimiser and does the updates."""
    if not (alg.actor.is_recurrent and alg.critic.is_recurrent):
        raise OverlapError(
            "train.overlap needs recurrent actor and critic: rsl_rl shuffles MLP mini-batches "
            "with the global random generator, which the sampling thread uses at the same time"
        )
    if not isinstance(alg.actor.distribution, GaussianDistribution):
        raise OverlapError(
            "train.overlap samples actions with a generator of its own and supports the "
            f"GaussianDistribution only, not {type(alg.actor.distribution).__name__}"
        )
    sampler = copy.copy(alg)
    sampler.actor = copy.deepcopy(alg.actor)
    distribution = sampler.actor.distribution

    def sample() -> torch.Tensor:  # Normal.sample(), from the sampler's generator
        d = distribution._distribution
        return torch.normal(d.loc, d.scale, generator=generator)

    distribution.sample = sample
    sampler.critic = copy.deepcopy(alg.critic)
    sampler.transition = RolloutStorage.Transition()
    st = alg.storage
    sampler.storage = RolloutStorage(
        st.training_type,
        st.num_envs,
        st.num_transitions_per_env,
        st.observations[0],
        list(st.actions.shape[2:]),
        st.device,
    )
    return sampler


def _sync(sampler, alg) -> None:
    """The sampler's weights and normaliser statistics from the learner (not its hidden states,
    which belong to the environments it is stepping)."""
    sampler.actor.load_state_dict(alg.actor.state_dict())
    sampler.critic.load_state_dict(alg.critic.state_dict())


def _hand_over_hidden_states(sampler, alg) -> None:
    """The environments' recurrent states onto the learner's modules, where checkpoints and the
    synchronous runner keep them."""
    for src, dst in ((sampler.actor, alg.actor), (sampler.critic, alg.critic)):
        h = src.get_hidden_state()
        if h is not None:
            h = tuple(x.clone() for x in h) if isinstance(h, tuple) else h.clone()
        dst.reset(hidden_state=h)


def learn_overlapped(runner, iterations: int, drain_due: Callable[[int], bool]) -> None:
    """``runner.learn(iterations)`` with overlapped updates; ``runner.iteration_callbacks`` are
    called once per iteration, after its collection, with the loss of the last finished update."""
    alg, env, cfg, logger = runner.alg, runner.env, runner.cfg, runner.logger
    generator = torch.Generator()
    generator.set_state(torch.get_rng_state())
    sampler = _sampler(alg, generator)
    storages = [sampler.storage, alg.storage]
    obs = env.get_observations().to(runner.device)
    alg.train_mode()
    sampler.actor.train()
    sampler.critic.train()
    logger.init_logging_writer()
    start_it = (
        0 if runner.current_learning_iteration is None else runner.current_learning_iteration + 1
    )
    total_it = start_it + iterations
    pool = ThreadPoolExecutor(1, thread_name_prefix="ppo-learner")
    pending: Future | None = None
    last: tuple[dict, dict] = ({}, {})

    def update(storage) -> tuple[dict, dict]:
        alg.storage = storage
        with torch.inference_mode(False):
            return alg.update()

    try:
        for it in range(start_it, total_it):
            start = time.time()
            sampler.storage = storages[it % 2]
            nonfinite: dict[str, torch.Tensor] = {}
            with torch.inference_mode():
                for _ in range(cfg["num_steps_per_env"]):
                    actions = sampler.act(obs)
                    obs, rewards, dones, extras = env.step(actions.to(env.device))
                    if cfg.get("check_for_nan", True):
                        for source, flag in find_nonfinite(obs, rewards, dones, extras).items():
                            nonfinite[source] = (
                                nonfinite[source] | flag if source in nonfinite else flag
                            )
                    obs, rewards, dones = (
                        obs.to(runner.device),
                        rewards.to(runner.device),
                        dones.to(runner.device),
                    )
                    step_dict = sampler.process_env_step(obs, rewards, dones, extras)
                    logger.process_env_step(dones, extras, step_dict)
                raise_if_nonfinite(nonfinite)
                sampler.compute_returns(obs)
            collect_time = time.time() - start
            start = time.time()
            if pending is not None:
                last = pending.result()
                pending = None
                _sync(sampler, alg)
            if drain_due(it):  # learn this batch now: the callbacks may checkpoint
                last = update(sampler.storage)
                _sync(sampler, alg)
                _hand_over_hidden_states(sampler, alg)
                generator.set_state(torch.get_rng_state())
            else:
                pending = pool.submit(update, sampler.storage)
            learn_time = time.time() - start
            runner.current_learning_iteration = it
            loss_dict, stats_dict = last
            for callback in runner.iteration_callbacks:
                callback(runner, it, loss_dict, stats_dict)
            logger.log(
                it=it,
                start_it=start_it,
                total_it=total_it,
                collect_time=collect_time,
                learn_time=learn_time,
                loss_dict=loss_dict,
                stats_dict=stats_dict,
            )
        if pending is not None:  # a caller's drain_due said no for the last iteration
            last = pending.result()
            _sync(sampler, alg)
            _hand_over_hidden_states(sampler, alg)
    except BaseException:
        if pending is not None:
            pending.cancel()
            with contextlib.suppress(BaseException):  # the first error is the one to report
                pending.result()
        logger.abort_logging_writer()
        raise
    finally:
        pool.shutdown(wait=True)
    logger.stop_logging_writer()
