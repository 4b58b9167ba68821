"""The SAC update of sac/src/update.rs written in PyTorch: same networks (2x128 ReLU
MLPs, tanh-squashed Gaussian actor with log_std squashed into [-5, 2], twin critics with
Polyak targets), same losses, Adam, automatic entropy tuning, same batch size and thread
count. Times updates on a fixed random batch and prints one JSON line.

    python bench/sac_update_pytorch.py UPDATES BATCH HIDDEN THREADS
"""
import json
import math
import sys
import time

import numpy as np
import torch
from torch import nn

OBS, ACT = 21, 3
updates, batch, hidden, threads = (int(a) for a in sys.argv[1:5])
torch.set_num_threads(threads)
torch.manual_seed(0)
GAMMA, TAU, LR, LO, HI = 0.99, 0.005, 3e-4, -5.0, 2.0


class Actor(nn.Module):
    def __init__(self):
        super().__init__()
        self.fc1, self.fc2 = nn.Linear(OBS, hidden), nn.Linear(hidden, hidden)
        self.mean, self.log_std = nn.Linear(hidden, ACT), nn.Linear(hidden, ACT)

    def sample(self, obs):
        h = torch.relu(self.fc2(torch.relu(self.fc1(obs))))
        mean = self.mean(h)
        log_std = LO + 0.5 * (HI - LO) * (torch.tanh(self.log_std(h)) + 1)
        eps = torch.randn_like(mean)
        action = torch.tanh(mean + log_std.exp() * eps)
        gaussian = -0.5 * eps.pow(2) - log_std - 0.5 * math.log(2 * math.pi)
        log_prob = (gaussian - torch.log(1 - action.pow(2) + 1e-6)).sum(1, keepdim=True)
        return action, log_prob


def critic():
    return nn.Sequential(nn.Linear(OBS + ACT, hidden), nn.ReLU(), nn.Linear(hidden, hidden),
                         nn.ReLU(), nn.Linear(hidden, 1))


actor, q1, q2, q1_t, q2_t = Actor(), critic(), critic(), critic(), critic()
q1_t.load_state_dict(q1.state_dict())
q2_t.load_state_dict(q2.state_dict())
log_alpha = torch.tensor([math.log(0.1)], requires_grad=True)
actor_opt = torch.optim.Adam(actor.parameters(), lr=LR)
critic_opt = torch.optim.Adam(list(q1.parameters()) + list(q2.parameters()), lr=LR)
alpha_opt = torch.optim.Adam([log_alpha], lr=LR)

rng = np.random.default_rng(0)
data = dict(obs=rng.uniform(-1, 1, (batch, OBS)), act=rng.uniform(-1, 1, (batch, ACT)),
            rew=rng.uniform(-0.05, 0.05, (batch, 1)), next=rng.uniform(-1, 1, (batch, OBS)),
            term=(rng.uniform(0, 1, (batch, 1)) < 0.05))
data = {k: v.astype(np.float32) for k, v in data.items()}


def update():
    obs, act, rew = (torch.from_numpy(data[k]) for k in ("obs", "act", "rew"))
    nxt, term = torch.from_numpy(data["next"]), torch.from_numpy(data["term"])
    alpha = log_alpha.exp().detach()
    with torch.no_grad():
        next_a, next_lp = actor.sample(nxt)
        x = torch.cat([nxt, next_a], 1)
        target = rew + (1 - term) * GAMMA * (torch.min(q1_t(x), q2_t(x)) - alpha * next_lp)
    x = torch.cat([obs, act], 1)
    critic_loss = (q1(x) - target).pow(2).mean() + (q2(x) - target).pow(2).mean()
    critic_opt.zero_grad()
    critic_loss.backward()
    critic_opt.step()
    pi, lp = actor.sample(obs)
    x = torch.cat([obs, pi], 1)
    actor_loss = (alpha * lp - torch.min(q1(x), q2(x))).mean()
    actor_opt.zero_grad()
    actor_loss.backward()
    actor_opt.step()
    alpha_loss = (-log_alpha.exp() * (lp.detach() - ACT)).mean()
    alpha_opt.zero_grad()
    alpha_loss.backward()
    alpha_opt.step()
    with torch.no_grad():
        for net, tgt in ((q1, q1_t), (q2, q2_t)):
            for p, t in zip(net.parameters(), tgt.parameters()):
                t.mul_(1 - TAU).add_(p, alpha=TAU)


for _ in range(20):
    update()
start = time.perf_counter()
for _ in range(updates):
    update()
seconds = time.perf_counter() - start
print(json.dumps({"implementation": "pytorch (python)", "batch": batch, "hidden": hidden,
                  "threads": threads, "updates": updates, "seconds": round(seconds, 4),
                  "updates_per_second": round(updates / seconds, 1)}))
