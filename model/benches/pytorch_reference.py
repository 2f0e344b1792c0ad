"""The same training step in PyTorch on this CPU, as the floor for `--bench speed`.

The You2Me network at the `paper` size (methods.md, issue 7): per frame m_t (135) + o_t (50)
+ x_t = BatchNorm(W_x s_t) (E = 256, s_t 64-d as in the Rust bench's synthetic data) + z_t =
Embedding(K, E) of the previous cluster; a 2-layer LSTM (D = 512); a linear layer to K logits;
cross-entropy; Adam at 1e-3 with the global gradient norm clipped to 5. Upper (K = 700) and
lower (K = 100) networks, one batch of B x W = 32 x 512 frames each, as the Rust bench times.

    python3 model/benches/pytorch_reference.py [--threads N] [--steps S]

Prints training frames/s through both networks (B*W / (t_upper + t_lower), the median step
after one warm-up step) and inference frames/s of both networks decoding frame by frame with
the argmax fed back (batch 1, as `predict_with` runs).
"""

import argparse
import statistics
import time

import torch
from torch import nn

M, O, S, E, D, B, W = 135, 50, 64, 256, 512, 32, 512


class You2MeNet(nn.Module):
    def __init__(self, k):
        super().__init__()
        self.wx = nn.Linear(S, E)
        self.bn = nn.BatchNorm1d(E)
        self.emb = nn.Embedding(k, E)
        self.lstm = nn.LSTM(M + O + E + E, D, num_layers=2, batch_first=True)
        self.head = nn.Linear(D, k)

    def inputs(self, m, o, s, prev):
        b, t, _ = m.shape
        x = self.bn(self.wx(s).reshape(b * t, E)).reshape(b, t, E)
        return torch.cat([m, o, x, self.emb(prev)], dim=-1)

    def forward(self, m, o, s, prev):
        h, _ = self.lstm(self.inputs(m, o, s, prev))
        return self.head(h)


def train_step_seconds(k, steps):
    torch.manual_seed(1)
    net = You2MeNet(k)
    opt = torch.optim.Adam(net.parameters(), lr=1e-3)
    m, o, s = torch.randn(B, W, M), torch.rand(B, W, O), torch.randn(B, W, S)
    target = torch.randint(0, k, (B, W))
    prev = torch.roll(target, 1, dims=1)
    times = []
    for i in range(steps + 1):
        t0 = time.perf_counter()
        opt.zero_grad()
        loss = nn.functional.cross_entropy(net(m, o, s, prev).reshape(B * W, k), target.reshape(-1))
        loss.backward()
        nn.utils.clip_grad_norm_(net.parameters(), 5.0)
        opt.step()
        if i > 0:
            times.append(time.perf_counter() - t0)
    return statistics.median(times), net


@torch.no_grad()
def decode_seconds(nets, frames):
    for n in nets:
        n.eval()
    m, o, s = torch.randn(1, frames, M), torch.rand(1, frames, O), torch.randn(1, frames, S)
    t0 = time.perf_counter()
    for net in nets:
        x = net.bn(net.wx(s[0])).unsqueeze(0)
        state = None
        prev = torch.zeros(1, 1, dtype=torch.long)
        for t in range(frames):
            b = torch.cat([m[:, t : t + 1], o[:, t : t + 1], x[:, t : t + 1], net.emb(prev)], dim=-1)
            h, state = net.lstm(b, state)
            prev = net.head(h).argmax(dim=-1)
    return time.perf_counter() - t0


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--steps", type=int, default=3)
    p.add_argument("--frames", type=int, default=2000)
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    tu, up = train_step_seconds(700, a.steps)
    tl, low = train_step_seconds(100, a.steps)
    print(f"pytorch {torch.__version__}, {a.threads} threads")
    print(f"training: upper {tu:.2f} s, lower {tl:.2f} s per step of {B}x{W}; "
          f"{B * W / (tu + tl):.0f} frames/s through both networks")
    td = decode_seconds([up, low], a.frames)
    print(f"inference: {a.frames / td:.0f} frames/s (both networks, frame by frame, argmax fed back)")


if __name__ == "__main__":
    main()
