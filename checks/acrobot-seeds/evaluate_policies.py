"""checks/acrobot-seeds: each finished run's model.zip on gymnasium's Acrobot-v1 (the env SB3 trains
on), 16 envs, sampled actions as in training, N episodes per policy: are jax-trained policies better
on the same env?

Run from the repository root after the commands in the README ("The engines at full budget,
Acrobot-v1"); it reads each run's model.zip and vecnormalize.pkl, which git does not keep:

    .venv/bin/python checks/acrobot-seeds/evaluate_policies.py 64 > checks/acrobot-seeds/policies.txt

policies.txt was made when the sb3 side had seeds 0-9 only (the jax side: seeds 10-39, the runs
made here with their model.zip).
"""
import glob, sys
import numpy as np, gymnasium as gym
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize
N = int(sys.argv[1]) if len(sys.argv) > 1 else 64
res = {}
for eng in ["jax", "sb3"]:
    for run in sorted(glob.glob(f"checks/acrobot-seeds/paper/{eng}/Acrobot-v1/constant/seed_*")):
        if not glob.glob(run + "/model.zip") or not glob.glob(run + "/result.json"): continue
        venv = VecNormalize.load(run + "/vecnormalize.pkl", DummyVecEnv([lambda: gym.make("Acrobot-v1")] * 16))
        venv.training = False; venv.norm_reward = False
        venv.seed(12345)
        model = PPO.load(run + "/model.zip", device="cpu")
        model.set_random_seed(777)
        obs = venv.reset(); ret = np.zeros(16); done_returns = []
        while len(done_returns) < N:
            act, _ = model.predict(obs, deterministic=False)
            obs, r, d, _ = venv.step(act)
            ret += venv.get_original_reward()
            for i in np.flatnonzero(d):
                done_returns.append(ret[i]); ret[i] = 0
        res.setdefault(eng, []).append(np.mean(done_returns[:N]))
        print(eng, run.split("/")[-1], round(res[eng][-1], 2), flush=True)
from scipy import stats
j, s = np.array(res["jax"]), np.array(res["sb3"])
print(f"jax n={len(j)} {j.mean():.2f}  sb3 n={len(s)} {s.mean():.2f}  diff {j.mean()-s.mean():+.2f}  welch p={stats.ttest_ind(j, s, equal_var=False).pvalue:.3f}")
