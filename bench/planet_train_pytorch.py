"""The PlaNet model-training step of planner/src/trainer.rs written in PyTorch: the
same recurrent state-space model (GRU cell 200, stochastic 30, 200-unit MLPs: 2-layer encoder
and decoders, one-hidden-layer prior and posterior, softplus + 0.1 standard deviations), the
same loss (half squared errors of observation and scaled reward, KL with 3 free nats per
frame, masked means), Adam (lr 1e-3, eps 1e-4) with global-norm clipping at 1000, the same
batch, chunk and thread count. Times steps on one fixed batch and prints one JSON line.

    python bench/planet_train_pytorch.py STEPS BATCH CHUNK THREADS
"""
import json
import sys
import time

import torch
from torch import nn
from torch.nn import functional as F

OBS, ACT, DET, STO, HID = 21, 3, 200, 30, 200
MIN_STD, FREE_NATS, REWARD_SCALE = 0.1, 3.0, 10.0
steps, batch, chunk, threads = (int(a) for a in sys.argv[1:5])
torch.set_num_threads(threads)
torch.manual_seed(0)


def mlp(i, o):
    return nn.Sequential(nn.Linear(i, HID), nn.ReLU(), nn.Linear(HID, HID), nn.ReLU(), nn.Linear(HID, o))


class Rssm(nn.Module):
    def __init__(self):
        super().__init__()
        self.encoder = nn.Sequential(nn.Linear(OBS, HID), nn.ReLU(), nn.Linear(HID, HID), nn.ReLU())
        self.input = nn.Linear(STO + ACT, HID)
        self.gru = nn.GRUCell(HID, DET)
        self.prior = nn.Sequential(nn.Linear(DET, HID), nn.ReLU(), nn.Linear(HID, 2 * STO))
        self.posterior = nn.Sequential(nn.Linear(DET + HID, HID), nn.ReLU(), nn.Linear(HID, 2 * STO))
        self.obs_decoder = mlp(DET + STO, OBS)
        self.reward_decoder = mlp(DET + STO, 1)

    @staticmethod
    def gaussian(out):
        mean, raw = out.chunk(2, -1)
        return mean, F.softplus(raw) + MIN_STD

    def loss(self, obs, actions, rewards, mask, reward_mask):
        t, b = obs.shape[:2]
        embedded = self.encoder(obs)
        h = obs.new_zeros(b, DET)
        z = obs.new_zeros(b, STO)
        features, kls = [], []
        for k in range(t):
            h = self.gru(torch.relu(self.input(torch.cat([z, actions[k]], -1))), h)
            pm, ps = self.gaussian(self.prior(h))
            qm, qs = self.gaussian(self.posterior(torch.cat([h, embedded[k]], -1)))
            z = qm + qs * torch.randn_like(qm)
            kl = (0.5 * ((qs / ps) ** 2 + ((qm - pm) / ps) ** 2 - 1) - torch.log(qs / ps)).sum(-1)
            kls.append(kl)
            features.append(torch.cat([h, z], -1))
        features, kl = torch.stack(features), torch.stack(kls)
        frames = mask.sum().clamp_min(1)
        observation = (0.5 * (self.obs_decoder(features) - obs).pow(2).sum(-1) * mask).sum() / frames
        reward = (0.5 * (self.reward_decoder(features).squeeze(-1) - REWARD_SCALE * rewards).pow(2)
                  * reward_mask).sum() / reward_mask.sum().clamp_min(1)
        kl_loss = (kl.clamp_min(FREE_NATS) * mask).sum() / frames
        return observation + reward + kl_loss


model = Rssm()
opt = torch.optim.Adam(model.parameters(), lr=1e-3, eps=1e-4)
frames = chunk + 1
obs = torch.randn(frames, batch, OBS)
actions = torch.rand(frames, batch, ACT) * 2 - 1
actions[0] = 0
rewards = torch.rand(frames, batch) * 0.06
mask = torch.ones(frames, batch)
reward_mask = torch.ones(frames, batch)
reward_mask[0] = 0


def step():
    loss = model.loss(obs, actions, rewards, mask, reward_mask)
    opt.zero_grad()
    loss.backward()
    torch.nn.utils.clip_grad_norm_(model.parameters(), 1000.0)
    opt.step()


for _ in range(3):
    step()
start = time.perf_counter()
for _ in range(steps):
    step()
seconds = time.perf_counter() - start
print(json.dumps({"implementation": "PyTorch (Python)", "batch": batch, "chunk": chunk,
                  "threads": threads, "steps": steps, "seconds": round(seconds, 4),
                  "steps_per_second": round(steps / seconds, 3)}))
