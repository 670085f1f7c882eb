#!/usr/bin/python3
# Python PyTorch twin of the C++ deepfake training step (common/deepfake/networks.cc and
# trainer.cc), for the side-by-side speed comparison in bench_compare.sh. The model, the
# augmentation and the loss/optimiser sequence mirror Trainer::Step op for op; keep the two
# in sync when either changes. Run with Debian's /usr/bin/python3 (python3-torch 1.13).
import argparse
import math
import statistics
import time

import torch
import torch.nn as nn
import torch.nn.functional as F


def stage_count(res, bottleneck_max):
    k = 0
    while res // (1 << k) > bottleneck_max and res % (1 << (k + 1)) == 0:
        k += 1
    return k


class Encoder(nn.Module):
    def __init__(self, res, width, max_ch, latent, bottleneck_max):
        super().__init__()
        n = stage_count(res, bottleneck_max)
        layers, c_in = [], 3
        for i in range(n):
            c = min(width << i, max_ch)
            layers += [nn.Conv2d(c_in, c, 5, 2, 2), nn.LeakyReLU(0.1)]
            c_in = c
        self.convs = nn.Sequential(*layers)
        b = res >> n
        self.fc = nn.Linear(c_in * b * b, latent)

    def forward(self, x):
        return self.fc(self.convs(x).flatten(1))


class ResBlock(nn.Module):
    def __init__(self, c):
        super().__init__()
        self.c1 = nn.Conv2d(c, c, 3, 1, 1)
        self.c2 = nn.Conv2d(c, c, 3, 1, 1)

    def forward(self, x):
        y = self.c2(F.leaky_relu(self.c1(x), 0.2))
        return F.leaky_relu(x + y, 0.2)


class Decoder(nn.Module):
    def __init__(self, res, width, max_ch, latent, bottleneck_max, res_blocks):
        super().__init__()
        n = stage_count(res, bottleneck_max)
        self.b = res >> n
        self.c0 = min(width << n, max_ch)
        self.fc = nn.Linear(latent, self.c0 * self.b * self.b)
        layers, c_in = [], self.c0
        for j in range(n):
            c = min(width << (n - 1 - j), max_ch)
            layers += [nn.Conv2d(c_in, 4 * c, 3, 1, 1), nn.LeakyReLU(0.1), nn.PixelShuffle(2)]
            if res_blocks:
                layers.append(ResBlock(c))
            c_in = c
        self.ups = nn.Sequential(*layers)
        self.out = nn.Conv2d(c_in, 3, 1)

    def forward(self, z):
        x = self.fc(z).view(-1, self.c0, self.b, self.b)
        return self.out(self.ups(x)) + 0.5


class ImageDisc(nn.Module):
    def __init__(self, width):
        super().__init__()
        self.net = nn.Sequential(
            nn.Conv2d(3, width, 4, 2, 1), nn.LeakyReLU(0.2),
            nn.Conv2d(width, 2 * width, 4, 2, 1), nn.LeakyReLU(0.2),
            nn.Conv2d(2 * width, 4 * width, 4, 2, 1), nn.LeakyReLU(0.2),
            nn.Conv2d(4 * width, 1, 3, 1, 1))

    def forward(self, x):
        return torch.sigmoid(self.net(x))


class LatentDisc(nn.Module):
    def __init__(self, latent, hidden):
        super().__init__()
        self.net = nn.Sequential(nn.Linear(latent, hidden), nn.LeakyReLU(0.2),
                                 nn.Linear(hidden, hidden), nn.LeakyReLU(0.2),
                                 nn.Linear(hidden, 1))

    def forward(self, z):
        return torch.sigmoid(self.net(z))


def augment(x, gen, a):
    """Mirror of Augment() in trainer.cc: affine target, affine+warp input, colour jitter."""
    n, _, h, w = x.shape
    u = lambda *s: torch.rand(*s, generator=gen) * 2 - 1
    ang = u(n) * (a['rot_deg'] * math.pi / 180)
    sc = 1 + u(n) * a['scale']
    tx, ty = u(n) * a['shift'], u(n) * a['shift']
    cos, sin = torch.cos(ang) / sc, torch.sin(ang) / sc
    theta = torch.stack([torch.stack([cos, -sin, tx], 1), torch.stack([sin, cos, ty], 1)], 1)
    grid = F.affine_grid(theta, [n, 3, h, w], align_corners=False)
    flow = u(n, 2, a['warp_cells'], a['warp_cells']) * a['warp']
    flow = F.interpolate(flow, size=[h, w], mode='bilinear', align_corners=False)
    grid_in = grid + flow.permute(0, 2, 3, 1)
    tgt = F.grid_sample(x, grid, mode='bilinear', padding_mode='border', align_corners=False)
    inp = F.grid_sample(x, grid_in, mode='bilinear', padding_mode='border', align_corners=False)
    bright = u(n, 1, 1, 1) * a['brightness']
    contrast = 1 + u(n, 1, 1, 1) * a['contrast']
    gain = 1 + u(n, 3, 1, 1) * a['channel_gain']
    def jitter(t):
        mean = t.mean(dim=[1, 2, 3], keepdim=True)
        return ((t - mean) * contrast + mean + bright).mul(gain).clamp(0, 1)
    return jitter(inp), jitter(tgt)


def main():
    p = argparse.ArgumentParser()
    p.add_argument('--resolution', type=int, default=64)
    p.add_argument('--batch', type=int, default=16)
    p.add_argument('--steps', type=int, default=10)
    p.add_argument('--warmup_steps', type=int, default=2)
    p.add_argument('--threads', type=int, default=2)
    p.add_argument('--repeats', type=int, default=3)
    p.add_argument('--encoder_width', type=int, default=32)
    p.add_argument('--decoder_width', type=int, default=32)
    p.add_argument('--max_channels', type=int, default=256)
    p.add_argument('--latent_dim', type=int, default=512)
    p.add_argument('--bottleneck_max', type=int, default=4)
    p.add_argument('--disc_width', type=int, default=16)
    p.add_argument('--latent_disc_hidden', type=int, default=256)
    p.add_argument('--no_res_blocks', action='store_true')
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(1)
    r = args.resolution
    E = Encoder(r, args.encoder_width, args.max_channels, args.latent_dim, args.bottleneck_max)
    DA = Decoder(r, args.decoder_width, args.max_channels, args.latent_dim, args.bottleneck_max,
                 not args.no_res_blocks)
    DB = Decoder(r, args.decoder_width, args.max_channels, args.latent_dim, args.bottleneck_max,
                 not args.no_res_blocks)
    GI = ImageDisc(args.disc_width)
    GL = LatentDisc(args.latent_dim, args.latent_disc_hidden)
    ae_params = list(E.parameters()) + list(DA.parameters()) + list(DB.parameters())
    opt_ae = torch.optim.Adam(ae_params, lr=5e-5, betas=(0.5, 0.999))
    opt_gi = torch.optim.Adam(GI.parameters(), lr=5e-5, betas=(0.5, 0.999))
    opt_gl = torch.optim.Adam(GL.parameters(), lr=5e-5, betas=(0.5, 0.999))
    aug = dict(rot_deg=10.0, scale=0.05, shift=0.05, warp=0.03, warp_cells=5,
               brightness=0.1, contrast=0.1, channel_gain=0.05)
    gen = torch.Generator().manual_seed(2)
    data_a = torch.randint(0, 256, (64, 3, r, r), dtype=torch.uint8)
    data_b = torch.randint(0, 256, (64, 3, r, r), dtype=torch.uint8)
    w_img, w_lat = 0.1, 0.1

    def step(i):
        ia = torch.randint(0, data_a.shape[0], (args.batch,), generator=gen)
        ib = torch.randint(0, data_b.shape[0], (args.batch,), generator=gen)
        a = data_a.index_select(0, ia).float().div_(255)
        b = data_b.index_select(0, ib).float().div_(255)
        a_in, a_tgt = augment(a, gen, aug)
        z = E(torch.cat([a_in, b], 0))
        za, zb = z[:args.batch], z[args.batch:]
        ra, rb = DA(za), DB(zb)
        loss = (ra - a_tgt).abs().mean() + (rb - b).abs().mean()
        gan = i >= args.warmup_steps
        if gan:
            adv_img = (1 - GI(ra)).abs().mean()
            adv_lat = GL(za).abs().mean() + (1 - GL(zb)).abs().mean()
            loss = loss + w_img * adv_img + w_lat * adv_lat
        opt_ae.zero_grad()
        loss.backward()
        opt_ae.step()
        if gan:
            f_image = GI(ra.detach()).abs().mean() + (1 - GI(a_tgt)).abs().mean()
            opt_gi.zero_grad()
            f_image.backward()
            opt_gi.step()
            f_latent = GL(zb.detach()).abs().mean() + (1 - GL(za.detach())).abs().mean()
            opt_gl.zero_grad()
            f_latent.backward()
            opt_gl.step()
        return float(loss)

    for i in range(args.warmup_steps + 1):  # warm-up: allocator, GAN branch, Adam state
        step(i)
    rates, cpu_rates = [], []
    for _ in range(args.repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        for i in range(args.steps):
            step(args.warmup_steps + 1 + i)
        rates.append(args.steps / (time.perf_counter() - t0))
        cpu_rates.append(args.steps / (time.process_time() - c0))
    # Steps per CPU-second (all threads) is robust to other load on a shared machine.
    print('python res=%d batch=%d threads=%d it/s median=%.4f runs=%s it/cpu_s=%.4f' % (
        r, args.batch, args.threads, statistics.median(rates),
        ','.join('%.4f' % x for x in rates), statistics.median(cpu_rates)))


if __name__ == '__main__':
    main()
