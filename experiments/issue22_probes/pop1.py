# ruff: noqa  (exploratory probes, kept exactly as run)
# Exploratory probe of issue 22 (kept as run; numbers quoted in docs/search.md). Run from the repository root:
#   NT=1024 SE=5 python experiments/issue22_probes/pop1.py 8 128 40 0.5 0.5   (8 members x 128 states, pruned)
#   NT=1024 SE=10 python experiments/issue22_probes/pop1.py 1 64 200 0 0      (one member, 64-state minibatches)
import sys, json, time
from ripjax.search.gradient import SearchSettings
from ripjax.search.population import PopulationConfig, run_population
P, B, steps, prune, spread = (int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]), float(sys.argv[4]), float(sys.argv[5]))
lr = float(sys.argv[6]) if len(sys.argv) > 6 else 0.05
import os
N=int(os.environ.get("NT","1024"))
s = SearchSettings(init="C2", n_train=N, n_validation=4096, steps=steps, lr=lr)
sc=tuple(float(v) for v in os.environ.get("SC","1").split(","))
c = PopulationConfig(members=P, batch=B, prune=prune, spread=spread, temperature_scales=sc, score_every=int(os.environ.get("SE","5")))
r = run_population(s, c, final_measures=False, validate_every=1)
for h in r["history"]:
    print(h["step"], round(h["wall_s"],1), round(h["best_train_hard"],4), round(h.get("validation",-1),4), " ".join(f"{v:.3f}" for v in h["scores"]))
print("poles", r["poles"])
