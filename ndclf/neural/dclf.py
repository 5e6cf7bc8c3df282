"""The decomposed CLF W on full states: stacked subsystem networks (DCLF) or interpolated grids.

Both classes take full states ``x`` of shape ``(batch, n)`` in the paper's state order, project
them onto each subsystem's states and combine the subsystem values:

* ``combine="sum"``: W(x) = Σᵢ Vᵢ(zᵢ) (the paper's DCLF);
* ``combine="max"``: W(x) = maxᵢ Vᵢ(zᵢ) (the exact CLVF for decoupled subsystems with g = maxᵢ gᵢ;
  its gradient is that of the maximizing subsystem);
* ``combine="smoothmax"``: W(x) = τ·log((1/S)·Σᵢ exp(Vᵢ/τ)), a smooth maximum of temperature τ
  (``temperature``, units of V): maxᵢVᵢ − τ·log S ≤ W ≤ maxᵢVᵢ, W = 0 where every Vᵢ = 0, and
  ∇W = Σᵢ softmaxᵢ(V/τ)·∇Vᵢ, so near the max's switching surface both subsystems count.

:class:`DCLF` copies the subsystem networks' weights into stacked tensors (one slice per
subsystem, inputs zero-padded to a common width) so that every layer is one ``torch.bmm`` for all
subsystems. ``value_and_grad`` back-propagates by hand through that stack, with the feature map,
the input projection and the floor term folded into one first-layer matrix on full states.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Optional, Sequence

import torch
from torch import nn

from ndclf.grid_solver.value_grid import ValueGrid
from ndclf.neural.model import KIND_COS, KIND_SIN, SubsystemCLVF, apply_features

Tensor = torch.Tensor
METADATA_FILE = "dclf.json"
COMBINATIONS = ("sum", "max", "smoothmax")
#: default temperature τ of ``combine="smoothmax"`` (units of the subsystem values)
SMOOTHMAX_TEMPERATURE = 0.1


def _check_combine(combine: str) -> str:
    if combine not in COMBINATIONS:
        raise ValueError(
            f"combine must be one of {', '.join(map(repr, COMBINATIONS))}; got {combine!r}")
    return combine


def _check_states(x: Tensor, n: int) -> None:
    if not isinstance(x, torch.Tensor):
        raise TypeError(f"states must be a torch.Tensor, got {type(x).__name__}")
    if x.ndim != 2 or x.shape[1] != n:
        raise ValueError(f"full states must have shape (batch, {n}), got {tuple(x.shape)}")


def combine_values(values: Tensor, combine: str,
                   temperature: float = SMOOTHMAX_TEMPERATURE) -> tuple[Tensor, Tensor]:
    """Combine subsystem values ``(S, batch)`` into W ``(batch,)`` and the weights ``(S, batch)``
    of each subsystem's gradient in ∇W (all ones for the sum, the one-hot argmax for the max,
    the softmax of V/τ for the smooth max)."""
    if combine == "sum":
        return values.sum(0), torch.ones_like(values)
    if combine == "smoothmax":
        if not temperature > 0:
            raise ValueError(
                f"temperature must be > 0 for combine='smoothmax', got {temperature!r}")
        scaled = values / temperature
        w = temperature * (torch.logsumexp(scaled, 0) - torch.log(
            torch.tensor(float(values.shape[0]), dtype=values.dtype)))
        return w, torch.softmax(scaled, 0)
    top = values.argmax(0)
    weight = nn.functional.one_hot(top, values.shape[0]).T.to(values.dtype)
    return values.gather(0, top.unsqueeze(0))[0], weight


class DCLF(nn.Module):
    """W on full states from stacked subsystem networks.

    Args:
        networks: the subsystem :class:`SubsystemCLVF` modules; they must share ``hidden``,
            ``activation`` and ``output_features`` (the input widths may differ).
        states: for each network, the full-state indices it reads (its ``z`` in order).
        state_dim: n, the full state dimension.
        combine: ``"sum"`` or ``"max"``.
        names: subsystem names (for reports).
        metadata: free JSON-serializable facts kept with the module (``load_dclf`` fills it).

    The weights are copied at construction: rebuild the DCLF after changing a network.
    ``W(x)`` returns ``(batch,)`` in the module dtype (float32 unless ``.double()`` is called) and
    is differentiable by autograd; ``value_and_grad(x)`` uses the hand-written backward pass.
    """

    def __init__(self, networks: Sequence[SubsystemCLVF], states: Sequence[Sequence[int]],
                 state_dim: int, combine: str = "sum", names: Sequence[str] | None = None,
                 metadata: dict | None = None):
        super().__init__()
        if not networks or len(networks) != len(states):
            raise ValueError(f"need one state-index group per network, got {len(networks)} "
                             f"networks and {len(states)} groups")
        first = networks[0]
        for i, net in enumerate(networks):
            if (net.hidden, net.activation, net.output_features) != (
                    first.hidden, first.activation, first.output_features):
                raise ValueError(f"network {i} has hidden={net.hidden}, activation="
                                 f"{net.activation!r}, output_features={net.output_features}; "
                                 f"all must match network 0 to be stacked")
            if len(states[i]) != net.state_dim:
                raise ValueError(f"network {i} reads {net.state_dim} states but its group "
                                 f"{list(states[i])} has {len(states[i])}")
            if any(not 0 <= int(j) < state_dim for j in states[i]):
                raise ValueError(f"group {list(states[i])} has indices outside 0..{state_dim - 1}")
        self.state_dim = int(state_dim)
        self.combine = _check_combine(combine)
        self.temperature = SMOOTHMAX_TEMPERATURE  # τ of combine='smoothmax'
        self.activation = first.activation
        self.names = list(names) if names is not None else [f"sub{i}" for i in range(len(networks))]
        self.groups = [tuple(int(j) for j in g) for g in states]
        self.metadata = dict(metadata or {})
        S, F = len(networks), max(net.feature_dim for net in networks)
        index = torch.zeros(S, F, dtype=torch.long)
        kind = torch.zeros(S, F, dtype=torch.long)
        a, b, floor = torch.zeros(S, F), torch.zeros(S, F), torch.zeros(S, F)
        for s, net in enumerate(networks):
            m = net.feature_dim
            group = torch.tensor(self.groups[s], dtype=torch.long)
            index[s, :m] = group[net.slot_state]
            kind[s, :m], a[s, :m], b[s, :m] = net.slot_kind, net.slot_a, net.slot_b
            floor[s, :m] = net.slot_floor * net.epsilon
        self.has_angles = bool((kind != 0).any())
        self.register_buffer("slot_index", index.reshape(-1))
        self.register_buffer("slot_kind", kind.unsqueeze(1))  # (S, 1, F)
        self.register_buffer("slot_a", a.unsqueeze(1))
        self.register_buffer("slot_b", b.unsqueeze(1))
        # √ε on non-angle slots, 0 elsewhere
        self.register_buffer("sqrt_floor", floor.sqrt().unsqueeze(1))
        self.has_floor = bool((floor > 0).any())
        self.register_buffer("scale",
                             torch.stack([net.scale.detach() for net in networks]).reshape(S, 1))
        self.register_buffer("delta",
                             torch.stack([net.delta.detach() for net in networks]).reshape(S, 1))
        self.num_layers = len(first.layers)
        out_scale = first.output_features ** -0.5
        with torch.no_grad():
            for li in range(self.num_layers):
                out_w = first.layers[li].out_features
                in_w = F if li == 0 else first.layers[li].in_features
                weight = torch.zeros(S, in_w, out_w)
                for s, net in enumerate(networks):
                    wt = net.layers[li].weight.detach().T.float()
                    weight[s, :wt.shape[0]] = wt  # zero rows for padded input slots
                bias = torch.stack([net.layers[li].bias.detach().float() for net in networks])
                if li == self.num_layers - 1:  # fold the mean over the q outputs into the layer
                    weight, bias = weight * out_scale, bias * out_scale
                self.register_buffer(f"weight{li}", weight.contiguous())
                self.register_buffer(f"bias{li}", bias.unsqueeze(1).contiguous())
            f_star = torch.zeros(S, 1, F)
            phi_star = torch.zeros(S, 1, first.output_features)
            for s, net in enumerate(networks):
                anchor = net.anchor.unsqueeze(0)
                fs = net.features(anchor)
                f_star[s, 0, :fs.shape[1]] = fs[0]
                phi_star[s, 0] = net.phi(fs)[0]
            self.register_buffer("f_star", f_star)
            # the last layer outputs d = (φ − φ*)/√q directly: φ* folded into its bias
            last = self.num_layers - 1
            setattr(self, f"bias{last}", getattr(self, f"bias{last}") - phi_star * out_scale)

    @property
    def num_subsystems(self) -> int:
        """S, the number of stacked subsystem networks."""
        return len(self.groups)

    def _features(self, x: Tensor, p: "_Plan") -> Tensor:
        """Features ``(S, B, F)`` of the slots (the forward needs no derivatives)."""
        a, b = p.slot_a, p.slot_b
        S, F = a.shape[0], a.shape[2]
        z = x.to(a.dtype).index_select(1, p.slot_index).view(-1, S, F).transpose(0, 1)
        if not self.has_angles:  # fast path: every slot is affine
            return torch.addcmul(b, z, a)
        arg = a * z + b  # the ops of apply_features, without df/dz
        return torch.where(p.is_sin, torch.sin(arg), torch.where(p.is_cos, torch.cos(arg), arg))

    def _forward_layers(self, f: Tensor, p: "_Plan") -> Tensor:
        """φ for all subsystems at once, ``(S, B, q)``: the last layer's output d = (φ − φ*)/√q."""
        h = f
        last = self.num_layers - 1
        for li, (weight, bias) in enumerate(p.all_layers):
            pre = torch.baddbmm(bias, h, weight)
            if li == last:
                h = pre
            elif p.tanh:
                h = pre.tanh_()
            else:
                h = nn.functional.softplus(pre)
        return h

    def _values(self, f: Tensor, d: Tensor, p: "_Plan") -> Tensor:
        """Subsystem values ``(S, B)`` from the features and d = (φ − φ*)/√q (the last layer's
        output: it holds the 1/√q and the −φ*): scale·q/(√(q + δ²) + δ) with
        q = ‖d‖² + ‖e‖², e = √ε (f − f*) on the floor slots (see :mod:`ndclf.neural.model`)."""
        q = torch.linalg.vecdot(d, d)
        if self.has_floor:
            e = (f - p.f_star) * p.sqrt_floor
            q = q + torch.linalg.vecdot(e, e)
        root = torch.sqrt(q + p.delta_squared)
        return p.scale * q / (root + p.delta)

    def subsystem_values(self, x: Tensor) -> Tensor:
        """Vᵢ(zᵢ) for every subsystem, ``(S, batch)``, differentiable by autograd."""
        _check_states(x, self.state_dim)
        p = self._derived()
        f = self._features(x, p)
        return self._values(f, self._forward_layers(f, p), p)

    def forward(self, x: Tensor) -> Tensor:
        """W(x) ``(batch,)`` for full states ``(batch, n)`` (autograd-differentiable)."""
        values = self.subsystem_values(x)
        if self.combine == "sum":  # what combine_values does for the sum, without the weights
            return values.sum(0)
        return combine_values(values, self.combine, self.temperature)[0]

    # ------------------------------------------------------------------ derived tensors
    def _apply(self, fn, *args, **kwargs):
        # .to(), .double(), .float() … replace the buffers: the derived tensors go with them
        self.__dict__.pop("_plan", None)
        return super()._apply(fn, *args, **kwargs)

    def _load_from_state_dict(self, *args, **kwargs):
        self.__dict__.pop("_plan", None)
        return super()._load_from_state_dict(*args, **kwargs)

    def _derived(self) -> "_Plan":
        """The :class:`_Plan` of the current buffers, made on first use and again after
        ``.to()``/``.double()``/``load_state_dict`` (buffers changed in place by hand are not
        seen: rebuild the DCLF instead, as after changing a network)."""
        plan = self.__dict__.get("_plan")
        if plan is None:
            plan = self.__dict__["_plan"] = _Plan(self)
        return plan

    def value_and_grad(self, x: Tensor) -> tuple[Tensor, Tensor]:
        """``(W(x), ∇W(x))``, shapes ``(batch,)`` and ``(batch, n)``, by a hand-written backward.

        The feature map, the input projection and the floor term are folded into one matrix on
        full states (:class:`_Plan`), so that the first layer and the last step of the
        backward are one matmul each; each further layer is one ``bmm`` for all subsystems, and
        the activations' derivatives are the kernels autograd uses. Equal to autograd through
        :meth:`forward` to float rounding (the folded first layer rounds differently: about
        1e-7 relative in float32). Not tracked by autograd (use ``forward`` with autograd for a
        graph or higher derivatives).
        """
        _check_states(x, self.state_dim)
        p = self._derived()
        with torch.no_grad():
            x = x.to(p.matrix.dtype)
            B, S, H0, E = x.shape[0], p.num_subsystems, p.width, p.floor_width
            row = S * (H0 + E)
            inputs = x
            if p.angle_index is not None:
                u, du = apply_features(x.index_select(1, p.angle_index), p.angle_kind,
                                       p.angle_a, p.angle_b)
                inputs = torch.cat([x, u], 1)
            # (B, S·(H₀ + E)): every first pre-activation, subsystem by subsystem, then every e
            # (fresh and contiguous, so the as_strided views below index it directly)
            out = torch.addmm(p.bias, inputs, p.matrix)
            h = out.as_strided((S, B, H0), (H0, row, 1))
            saved = []  # per hidden layer: the tanh output, or the softplus input
            for weight, bias in p.layers:
                if p.tanh:
                    h = h.tanh()
                    saved.append(h)
                else:
                    saved.append(h)
                    h = nn.functional.softplus(h)
                h = torch.baddbmm(bias, h, weight)
            d = h  # (S, B, q): (φ − φ*)/√q
            q = torch.linalg.vecdot(d, d)
            if p.floor_width:  # e = √ε (f − f*) on the non-angle slots, (S, B, E)
                e = out.as_strided((S, B, E), (E, row, 1), S * H0)
                q = q.add_(torch.linalg.vecdot(e, e))
            root = torch.add(q, p.delta_squared).sqrt_()
            values = torch.div(q, root + self.delta).mul_(self.scale)
            coef = torch.div(self.scale, root)  # (S, B): dV/dd = coef·d, dV/de = coef·e
            if self.combine == "sum":
                w = values.sum(0)
            else:
                w, weight = combine_values(values, self.combine, self.temperature)
                coef = coef.mul_(weight)  # only the maximizing subsystem counts
            coef = coef.unsqueeze(-1)
            g = d * coef
            grad_out = torch.empty_like(out)
            g_first = grad_out.as_strided((S, B, H0), (H0, row, 1))
            if not p.layers:
                g_first.copy_(g)
            for li in range(len(p.layers) - 1, -1, -1):
                g = torch.bmm(g, p.transposed[li])
                dest = g_first if li == 0 else None
                if p.tanh:  # g·(1 − h²)
                    g = (torch.ops.aten.tanh_backward(g, saved[li]) if dest is None else
                         torch.ops.aten.tanh_backward.grad_input(g, saved[li], grad_input=dest))
                else:  # g·sigmoid(pre)
                    g = (torch.ops.aten.softplus_backward(g, saved[li], 1.0, 20.0) if dest is None
                         else torch.ops.aten.softplus_backward.grad_input(
                             g, saved[li], 1.0, 20.0, grad_input=dest))
            if p.floor_width:
                torch.mul(e, coef, out=grad_out.as_strided((S, B, E), (E, row, 1), S * H0))
            grad = torch.mm(grad_out, p.matrix_t)  # (B, n + angle slots)
            if p.angle_index is not None:
                n = self.state_dim
                grad = grad[:, :n].index_add(1, p.angle_index, grad[:, n:] * du)
        return w, grad

    def with_combine(self, combine: str) -> "DCLF":
        """A shallow copy sharing the stacked weights but combining with ``combine``."""
        other = copy.copy(self)
        other.combine = _check_combine(combine)
        return other


class _Plan:
    """Tensors derived from a :class:`DCLF`'s buffers for ``forward`` and ``value_and_grad``.

    The first layer as one matrix on full states: ``matrix`` ``(n + A, S·(H₀ + E))`` and
    ``bias`` ``(S·(H₀ + E),)``, H₀ the first layer's width, E the most floor slots of a
    subsystem. Column block s of the first S·H₀ columns is subsystem s's first pre-activation:
    row i < n holds Σ a_j·weight0[s, j, :] over the affine feature slots j of subsystem s that
    read state i (f_j = a_j·x_i + b_j), the bias holds bias0[s] + Σ b_j·weight0[s, j]; the A rows
    after n are the weights of the angle slots (sin or cos of a state, computed on the way in:
    ``angle_index``, ``angle_kind``, ``angle_a``, ``angle_b`` of shape ``(A,)``, None without
    angles). The last S·E columns, E per subsystem, give the floor term e = √ε·(f − f*) of its
    floor slots (linear in x; zero columns pad a subsystem with fewer). So ``inputs @ matrix +
    bias`` is every first pre-activation and every e at once, and ``grad_out @ matrix_t`` takes
    their gradients back to the inputs. (The pre-activations side by side let the first
    activation run over S·H₀ contiguous values per row.)

    ``all_layers``: ``(weight (S, in, out), bias (S, 1, out))`` of every stacked layer (the
    buffers themselves), ``layers`` those after the first, ``transposed`` their weights
    transposed (contiguous), for the backward; ``delta_squared`` δ² ``(S, 1)``; ``is_sin``,
    ``is_cos`` the angle-slot masks ``(S, 1, F)``; ``slot_index``, ``slot_a``, ``slot_b``,
    ``f_star``, ``sqrt_floor``, ``scale``, ``delta``: the buffers themselves. The folded
    matrix is built in float64 and stored in the buffers' dtype and device.
    """

    def __init__(self, W: "DCLF"):
        dtype, device = W.weight0.dtype, W.weight0.device
        S, F, H = W.weight0.shape
        n = W.state_dim
        index = W.slot_index.view(S, F).tolist()
        kind = W.slot_kind.view(S, F).tolist()
        a = W.slot_a.view(S, F).double()
        b = W.slot_b.view(S, F).double()
        floor = W.sqrt_floor.view(S, F).double()
        f_star = W.f_star.view(S, F).double()
        w0, b0 = W.weight0.double(), W.bias0.double().reshape(S, H)
        angles = [(s, j) for s in range(S) for j in range(F) if kind[s][j] != 0]
        floors = [[j for j in range(F) if float(floor[s, j]) > 0] for s in range(S)]
        E = max(len(f) for f in floors)
        matrix = torch.zeros(n + len(angles), S * (H + E), dtype=torch.float64, device=device)
        bias = torch.zeros(S * (H + E), dtype=torch.float64, device=device)
        for s in range(S):
            cols = slice(s * H, (s + 1) * H)
            bias[cols] = b0[s]
            for j in range(F):
                if kind[s][j] == 0:  # affine slot (padding slots have a = b = 0)
                    matrix[index[s][j], cols] += a[s, j] * w0[s, j]
                    bias[cols] += b[s, j] * w0[s, j]
            for m, j in enumerate(floors[s]):
                matrix[index[s][j], S * H + s * E + m] = floor[s, j] * a[s, j]
                bias[S * H + s * E + m] = floor[s, j] * (b[s, j] - f_star[s, j])
        for k, (s, j) in enumerate(angles):
            matrix[n + k, s * H:(s + 1) * H] = w0[s, j]
        self.num_subsystems, self.width, self.floor_width = S, H, E
        self.tanh = W.activation == "tanh"
        self.matrix = matrix.to(dtype)
        self.matrix_t = self.matrix.T.contiguous()
        self.bias = bias.to(dtype)
        self.angle_index = self.angle_kind = self.angle_a = self.angle_b = None
        if angles:
            self.angle_index = torch.tensor([index[s][j] for s, j in angles], device=device)
            self.angle_kind = torch.tensor([kind[s][j] for s, j in angles], device=device)
            self.angle_a = torch.tensor([float(a[s, j]) for s, j in angles], dtype=dtype,
                                        device=device)
            self.angle_b = torch.tensor([float(b[s, j]) for s, j in angles], dtype=dtype,
                                        device=device)
        self.all_layers = [(getattr(W, f"weight{li}"), getattr(W, f"bias{li}"))
                           for li in range(W.num_layers)]
        self.layers = self.all_layers[1:]
        self.transposed = [w.transpose(1, 2).contiguous() for w, _ in self.layers]
        self.delta_squared = W.delta * W.delta
        for name in ("slot_index", "slot_a", "slot_b", "f_star", "sqrt_floor", "scale", "delta"):
            setattr(self, name, getattr(W, name))  # the buffers, read without Module.__getattr__
        self.is_sin, self.is_cos = W.slot_kind == KIND_SIN, W.slot_kind == KIND_COS


class GridDCLF:
    """W on full states from interpolated subsystem :class:`ValueGrid`s (the reference).

    Args:
        grids: one ValueGrid per subsystem. states: full-state indices of each grid's axes.
        state_dim: n. combine: ``"sum"`` or ``"max"``. names: subsystem names.
        dtype: dtype of the returned values (default float32, like :class:`DCLF`).

    Interpolation follows :class:`ValueGrid` (off-box states are clamped to the box).
    """

    def __init__(self, grids: Sequence[ValueGrid], states: Sequence[Sequence[int]], state_dim: int,
                 combine: str = "sum", names: Sequence[str] | None = None,
                 dtype: torch.dtype = torch.float32):
        if not grids or len(grids) != len(states):
            raise ValueError(f"need one state-index group per grid, got {len(grids)} grids and "
                             f"{len(states)} groups")
        for i, (vg, g) in enumerate(zip(grids, states)):
            if len(g) != vg.ndim:
                raise ValueError(
                    f"grid {i} has {vg.ndim} axes but its group {list(g)} has {len(g)}")
        self.grids = list(grids)
        self.groups = [tuple(int(j) for j in g) for g in states]
        self.state_dim = int(state_dim)
        self.combine = _check_combine(combine)
        self.temperature = SMOOTHMAX_TEMPERATURE  # τ of combine='smoothmax'
        self.names = list(names) if names is not None else [f"sub{i}" for i in range(len(grids))]
        self.dtype = dtype

    @property
    def num_subsystems(self) -> int:
        """S, the number of subsystem grids."""
        return len(self.grids)

    def subsystem_values(self, x: Tensor) -> Tensor:
        """Vᵢ(zᵢ) for every subsystem, ``(S, batch)``."""
        _check_states(x, self.state_dim)
        return torch.stack([vg(x[:, list(g)])
                            for vg, g in zip(self.grids, self.groups)]).to(self.dtype)

    def __call__(self, x: Tensor) -> Tensor:
        """W(x) ``(batch,)``."""
        return combine_values(self.subsystem_values(x), self.combine, self.temperature)[0]

    def value_and_grad(self, x: Tensor) -> tuple[Tensor, Tensor]:
        """``(W(x), ∇W(x))`` with shapes ``(batch,)`` and ``(batch, n)``."""
        _check_states(x, self.state_dim)
        pairs = [vg.value_and_grad(x[:, list(g)]) for vg, g in zip(self.grids, self.groups)]
        values = torch.stack([v for v, _ in pairs]).to(self.dtype)
        w, weight = combine_values(values, self.combine, self.temperature)
        grad = torch.zeros(x.shape[0], self.state_dim, dtype=self.dtype, device=x.device)
        for s, ((_, gr), g) in enumerate(zip(pairs, self.groups)):
            grad[:, list(g)] += weight[s].unsqueeze(-1) * gr.to(self.dtype)
        return w, grad

    def with_combine(self, combine: str) -> "GridDCLF":
        """The same grids combined with ``combine``."""
        other = GridDCLF(self.grids, self.groups, self.state_dim, combine, self.names, self.dtype)
        other.temperature = self.temperature
        return other


# ---------------------------------------------------------------------------- loading
def read_metadata(directory: str | Path) -> dict:
    """The ``dclf.json`` of a checkpoint folder; raises FileNotFoundError naming the path."""
    path = Path(directory) / METADATA_FILE
    if not path.is_file():
        raise FileNotFoundError(f"{path} does not exist (run `ndclf fit CONFIG` first)")
    return json.loads(path.read_text())


def load_network(directory: str | Path, entry: dict) -> SubsystemCLVF:
    """One subsystem network from its metadata entry and ``<name>.pt`` state dict."""
    net = SubsystemCLVF.from_architecture(entry["architecture"])
    state = torch.load(Path(directory) / entry["file"], map_location="cpu", weights_only=True)
    net.load_state_dict(state)
    return net.eval()


def load_dclf(directory: str | Path, combine: str | None = None) -> DCLF:
    """The stacked :class:`DCLF` saved by ``ndclf fit`` in ``directory`` (``checkpoints/<system>``).

    Args:
        directory: folder holding ``dclf.json`` and one ``<subsystem>.pt`` per subsystem.
        combine: ``"sum"`` or ``"max"`` (default: the one recorded at fit time).
    """
    meta = read_metadata(directory)
    entries = meta["subsystems"]
    nets = [load_network(directory, e) for e in entries]
    return DCLF(nets, [e["states"] for e in entries], meta["state_dim"],
                combine=combine or meta.get("combine", "sum"),
                names=[e["name"] for e in entries], metadata=meta)


def load_grid_dclf(directory: str | Path, grid_dir: str | Path | None = None,
                   combine: str | None = None) -> GridDCLF:
    """The grid-backed W for a checkpoint folder: the ValueGrids its networks were fitted to.

    Args:
        directory: checkpoint folder (its ``dclf.json`` names the subsystems and their states).
        grid_dir: folder of ``<subsystem>.pt`` grids (default: the one recorded at fit time).
        combine: ``"sum"`` or ``"max"`` (default: the recorded one).
    """
    meta = read_metadata(directory)
    gdir = Path(grid_dir) if grid_dir is not None else Path(meta["grid_dir"])
    grids = []
    for e in meta["subsystems"]:
        path = gdir / f"{e['name']}.pt"
        if not path.is_file():
            raise FileNotFoundError(f"grid {path} does not exist (run `ndclf solve CONFIG`)")
        grids.append(ValueGrid.load(path))
    return GridDCLF(grids, [e["states"] for e in meta["subsystems"]], meta["state_dim"],
                    combine=combine or meta.get("combine", "sum"),
                    names=[e["name"] for e in meta["subsystems"]])
