"""``python -m train --algo ppo|recurrent-ppo|dqn [--config FILE] [--total-steps N] [--n-envs N] [--seed S]
[--out DIR] [--resume CHECKPOINT]``: train an OMF detection policy with RL (docs/training.md);
``python -m train --algo supervised|bc|dagger [--teacher NAME] [--minutes M] --out DIR``: a learned
detector from labelled flights (train/supervised.py, docs/learned_monitors.md);
``python -m train --algo finetune --init DETECTOR --out DIR``: PPO fine-tuning of one (train/finetune.py);
``python -m train --algo retune --init DETECTOR --tuning-suites S,... --out DIR``: its rule chosen again
(train/retune.py); ``python -m train --algo ensemble --members A,B,... --out DIR``: several detectors as
one, their probabilities averaged (``--algo ensemble-search --members ... --size K``: every K-network
mean ranked on the tuning flights); ``python -m train --algo gated --isolator A --gate B --out DIR``: the
isolator's lane probabilities capped by the gate's P(OMF) (train/ensemble.py)."""
from __future__ import annotations

import os

# numba's parallel env and torch share libgomp: with its default spin-waiting, the threads of one
# burn the cores the other needs (PPO ran at ~770 instead of ~1800 steps/s on 2 cores). Must be set
# before numba or torch load it.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import argparse  # noqa: E402
import sys  # noqa: E402

from .config import ALGOS, ConfigError  # noqa: E402


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m train", description=__doc__)
    ap.add_argument("--algo", help=f"one of {', '.join(ALGOS)} (required unless --resume), or supervised, bc, dagger, finetune, retune, ensemble, ensemble-search, gated "
                                   "(a learned detector: python -m train --algo supervised --help)")
    ap.add_argument("--config", metavar="FILE", help="rl-zoo3-style YAML (default: train/configs/<algo>.yml)")
    ap.add_argument("--total-steps", type=int, metavar="N", help="total environment steps (overrides n_timesteps)")
    ap.add_argument("--n-envs", type=int, metavar="N", help="plants in the batched env (overrides n_envs)")
    ap.add_argument("--seed", type=int, default=0, metavar="S", help="seed of the model and the env (default 0)")
    ap.add_argument("--out", metavar="DIR", help="output folder (default runs/<algo>_seed<S>)")
    ap.add_argument("--resume", metavar="CHECKPOINT", help="a checkpoint's model.zip: continue that run (SB3's full "
                    "load, cloudpickled schedules and replay buffer included: trusted files only)")
    ap.add_argument("--eval-freq", type=int, metavar="N", help="steps between dev evaluations (0: none)")
    ap.add_argument("--eval-scenarios", type=int, metavar="N", help="dev scenarios per evaluation")
    ap.add_argument("--checkpoint-freq", type=int, metavar="N", help="steps between checkpoints (0: none)")
    ap.add_argument("--torch-threads", type=int, default=1, metavar="N",
                    help="torch intra-op threads (default 1: the batched env uses the cores)")
    ap.add_argument("--env-threads", type=int, metavar="N",
                    help="numba threads of the batched env (default: all cores)")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    ap.add_argument("-v", "--verbose", type=int, default=0, help="SB3 verbosity (0, 1, 2)")
    return ap


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    from .supervised import LEARNED_ALGOS
    algo = next((argv[i + 1] for i, a in enumerate(argv[:-1]) if a == "--algo"),
                next((a.split("=", 1)[1] for a in argv if a.startswith("--algo=")), None))
    if algo in LEARNED_ALGOS:  # learned detectors from labelled flights (train/supervised.py)
        from .supervised import main as learned_main
        return learned_main(argv)
    if algo == "finetune":  # PPO fine-tuning of a learned detector (train/finetune.py)
        from .finetune import main as finetune_main
        return finetune_main(argv)
    if algo == "retune":  # the same detector, its decision rule chosen on other tuning suites (train/retune.py)
        from .retune import main as retune_main
        return retune_main(argv)
    if algo == "ensemble":  # several detectors as one, a rule of its own (train/ensemble.py)
        from .ensemble import main as ensemble_main
        return ensemble_main(argv)
    if algo == "ensemble-search":  # every K-network mean of the members, ranked on the tuning flights
        from .ensemble import main_search
        return main_search(argv)
    if algo == "gated":  # an isolator's lane capped by a gate's P(OMF), a rule of its own (train/ensemble.py)
        from .ensemble import main_gated
        return main_gated(argv)
    args = build_parser().parse_args(argv)
    from .trainer import train
    try:
        model, out, info = train(args.algo, args.config, args.total_steps, args.n_envs, args.seed, args.out,
                                 args.resume, args.eval_freq, args.eval_scenarios, args.checkpoint_freq,
                                 progress_bar=not args.no_progress, torch_threads=args.torch_threads,
                                 env_threads=args.env_threads,
                                 verbose=args.verbose, command=["python", "-m", "train", *argv])
    except ConfigError as exc:
        print(f"python -m train: error: {exc}", file=sys.stderr)
        return 2
    print(f"trained {info['total_steps']} steps in {info['wall_time_s']} s ({info['steps_per_s']} steps/s); "
          f"saved to {out}/")
    return 0


if __name__ == "__main__":
    sys.exit(main())
