"""The baseline of the speed comparison: the grid world of DESIGN §2 as a
straightforward Python implementation (lists, one world at a time), the
kind the paper's own platform ran. Not part of the package: the package's
rules are the Rust crates'. `vector.py` checks it plays exactly as the
native environment before timing it."""

from __future__ import annotations

MOVE, BLOCKED, TREE, CARRY, GOAL, TRAPPED = -2, -20, 20, -5, 400, -400


class PyGrid:
    def __init__(self, trees: list[list[int]], n_c=8, n_r=3, p_max=4, wrap=True, max_steps=100):
        self.n_c, self.n_r, self.p_max, self.wrap, self.max_steps = n_c, n_r, p_max, wrap, max_steps
        self.trees = [list(s) for s in trees]
        self.sector = self.ring = self.payload = self.steps = 0

    def _first_tree_ring(self, s: int) -> int:
        for r, t in enumerate(self.trees[s]):
            if t > 0:
                return r
        return self.n_r

    def _target(self, a: int):
        s, r = self.sector, self.ring
        if a == 0:
            return (s + 1, r) if s + 1 < self.n_c else ((0, r) if self.wrap else None)
        if a == 1:
            return (s - 1, r) if s > 0 else ((self.n_c - 1, r) if self.wrap else None)
        if a == 2:
            return (s, r + 1) if r + 1 < self.n_r else None
        return (s, r - 1) if r > 0 else None

    def _blocked(self, t) -> bool:
        first = self._first_tree_ring(t[0])
        return t[1] > first or (t[1] == first and self.payload >= self.p_max)

    def step(self, a: int):
        carry = CARRY * self.payload
        terminated = False
        t = self._target(a)
        if t is None:
            reward, event = MOVE + BLOCKED + carry, "out_of_bounds"
        elif self._blocked(t):
            reward, event = MOVE + BLOCKED + carry, "collision"
        else:
            self.sector, self.ring = t
            here = self.trees[t[0]][t[1]]
            if here > 0:
                n = min(here, self.p_max - self.payload)
                self.trees[t[0]][t[1]] -= n
                self.payload += n
                reward, event = TREE * n + carry, "cut"
            elif t == (0, 0) and self.payload > 0:
                reward, event = TREE * self.payload + carry, "store"
                self.payload = 0
                if not any(any(s) for s in self.trees):
                    reward, event, terminated = reward + GOAL, "goal", True
            else:
                reward, event = MOVE + carry, "move"
        self.steps += 1
        if not terminated and all(
            (tt := self._target(b)) is None or self._blocked(tt) for b in range(4)
        ):
            reward, event, terminated = reward + TRAPPED, "trapped", True
        truncated = not terminated and self.steps >= self.max_steps
        return self.features(), reward, terminated, truncated, event

    def features(self) -> list[float]:
        f = [0.0] * (self.n_c + self.n_r + self.p_max + 1)
        f[self.sector] = 1.0
        f[self.n_c + self.ring] = 1.0
        f[self.n_c + self.n_r + self.payload] = 1.0
        s3 = [-1.0] * (self.n_c * self.n_r)
        for s in range(self.n_c):
            r = self._first_tree_ring(s)
            if r < self.n_r and self.payload < self.p_max and (s, r) != (0, 0):
                s3[s * self.n_r + r] = ((s - self.sector) % self.n_c) / self.n_c
        if self.payload > 0:
            s3[0] = ((0 - self.sector) % self.n_c) / self.n_c
        return f + s3
