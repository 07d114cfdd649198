"""Where a single jax run's wall goes beyond its compile: cProfile of ``train()`` on the paper suite's
spec, constant clip, evaluation off, sorted by cumulative time (the README's "The jax engine: speed").

    .venv/bin/python benchmarks/profile_run.py CartPole-v1 100000 > benchmarks/measured/profile-cartpole.txt
"""
import cProfile, pstats, tempfile, time, sys
from pathlib import Path
import jax
from clipdecay.spec import load_suite
from clipdecay.engines.jax import train
comp=[0.0]
def on(ev, d, **_):
    if ev.startswith("/jax/core/compile/"): comp[0]+=d
jax.monitoring.register_event_duration_secs_listener(on)
env = sys.argv[1] if len(sys.argv)>1 else "CartPole-v1"
steps = int(sys.argv[2]) if len(sys.argv)>2 else 100000
spec = load_suite("paper").spec(env, "constant", 0, {"total_timesteps": steps, "eval_freq": 0}, engine="jax")
with tempfile.TemporaryDirectory() as out:
    pr = cProfile.Profile()
    t=time.perf_counter(); pr.enable(); train(spec, Path(out)/"r"); pr.disable(); wall=time.perf_counter()-t
print(f"wall {wall:.2f} compile {comp[0]:.2f} net {wall-comp[0]:.2f}")
st = pstats.Stats(pr); st.sort_stats("cumulative").print_stats(45)
