"""One index scheme for every flat array: a table of named fields per array, with units.

``Layout(name, table)`` turns a table of ``(field, size, unit, description)`` rows into consecutive named
slices.  Python code indexes with ``LAYOUT["field"]`` (a slice) or ``LAYOUT.at.field`` (the start); kernels
use the starts ``LAYOUT.at.field`` and sizes ``LAYOUT.n.field`` (named tuples that numba folds into
constants), never literal offsets.  ``LAYOUT.markdown()`` prints the table for the docs.

The arrays (batch first: ``[n_envs, N]``): ``STATE`` (the integrated state), ``CMD`` (the commands of one
control step), ``OUT`` (the outputs; the fields from ``iso_aw`` on accumulate over the substeps of one kernel
call), ``WORK`` (one vehicle's scratch buffer in the kernel) and ``NODE`` (the rows of the per-node block of
one track side).  The parameter vector's table is ``tracked_env.params.PARAMS`` and the soil table's
``tracked_env.params.SOIL``, built with the same class.

Wheels are numbered per side front to rear: 0..3 the torsion-bar road wheels, 4 the rear road wheel on the
tensioner; side 0 is left (+y), side 1 right (-y); a per-wheel array is ``[side * N_WHEELS + wheel]``.  The
generalized wheel coordinate ``q`` is the arm angle [rad] (below the rearward horizontal) for wheels 0..3
and the tensioner travel [m] (positive = rearward and down along the tensioner, tightening the track) for
wheel 4.

Track nodes per side run front to rear: node 0 is the sprocket's lowest point, nodes 0..5 the straight front
run down to the first road wheel, then four spans of 6 nodes each (shared end nodes are the wheel vertices
5, 10, 15, 20, 25).  Node ``N_SEG (w + 1) = 5 + 5 w`` is the vertex of wheel w.  Nodes 26 and 27 lie on the
track's wrap round the rear wheel (30 and 60 deg behind its lowest point): the entry into the soil when
reversing.
"""
from __future__ import annotations

from collections import namedtuple

N_SIDES = 2
N_WHEELS = 5                 # per side
N_ARMS = 4                   # torsion-bar wheels per side
N_WHEELS_ALL = N_SIDES * N_WHEELS
N_ACT = N_SIDES * N_ARMS     # actuators, one per torsion-bar station
N_SPANS = 4                  # catenary spans per side


def span_points_setting() -> int:
    """Points per catenary span (the paper's 6: x_i = i L / 5, i = 0..5), from the environment variable
    ``TRACKED_ENV_SPAN_POINTS`` (default 6; an integer in [3, 48]).  It sizes the state and the compiled
    kernels, so it is fixed per process: set it before importing ``tracked_env`` (a value other than the
    last one cached recompiles the kernels, ~20 s).  Used for the mesh-convergence study
    (``benchmarks/mesh.py``)."""
    import os
    raw = os.environ.get("TRACKED_ENV_SPAN_POINTS", "6")
    try:
        v = int(raw)
    except ValueError:
        v = None
    if v is None or not 3 <= v <= 48:
        raise ValueError(f"TRACKED_ENV_SPAN_POINTS = {raw!r} must be an integer in [3, 48] (points per span)")
    return v


N_PER_SPAN = span_points_setting()   # default x_i = i L / 5, i = 0..5
N_SEG = N_PER_SPAN - 1       # segments per span (and on the straight front run)
N_INTERIOR = N_SEG - 1       # unknown offsets per span
N_FRONT = N_SEG + 1          # nodes on the straight front run, sprocket bottom to the first wheel vertex
N_REAR_WRAP = 2              # nodes at 30 and 60 deg behind the rear wheel's lowest point
N_NODES = N_FRONT + N_SPANS * N_SEG + N_REAR_WRAP   # 28 per side
LAST_VERTEX = N_SEG * N_WHEELS                      # node 25, the rear wheel's vertex
NO_RECORD = -1.0                                     # ``rut_carry`` of a node without a rut record (placed, its
                                                     # soil memory replaced, above the original surface, on
                                                     # pavement or off the map): it reads the grid
N_AXES = 6                   # ISO 2631-1 seat axes: x, y, z, roll, pitch, yaw
N_BIQUAD = 4                 # biquad sections per axis


class Layout:
    """Consecutive named slices of one flat float64 array, from a table of (name, size, unit, description)."""

    def __init__(self, name: str, table):
        self.name = name
        self.table = tuple((str(f), int(n), str(u), str(d)) for f, n, u, d in table)
        names = [f for f, *_ in self.table]
        if len(set(names)) != len(names):
            raise ValueError(f"Layout {name}: duplicate field names")
        self.slices: dict[str, slice] = {}
        o = 0
        for f, n, _, _ in self.table:
            self.slices[f] = slice(o, o + n)
            o += n
        self.size = o
        tup = namedtuple(f"{name}_fields", names)
        self.at = tup(*(s.start for s in self.slices.values()))      # starts
        self.n = tup(*(n for _, n, _, _ in self.table))               # sizes
        self.units = {f: u for f, _, u, _ in self.table}

    def __getitem__(self, field: str) -> slice:
        try:
            return self.slices[field]
        except KeyError:
            raise ValueError(f"{self.name} has no field {field!r}; fields: {list(self.slices)}") from None

    def __contains__(self, field: str) -> bool:
        return field in self.slices

    def __iter__(self):
        return iter(self.slices)

    def markdown(self) -> str:
        rows = ["| field | index | unit | description |", "|---|---|---|---|"]
        for f, n, u, d in self.table:
            s = self.slices[f]
            idx = str(s.start) if n == 1 else f"{s.start}..{s.stop - 1}"
            rows.append(f"| `{f}` | {idx} | {u} | {d} |")
        return "\n".join(rows)


STATE = Layout("state", [
    ("pos", 3, "m", "hull CG position, world"),
    ("quat", 4, "-", "hull orientation, body->world, (w, x, y, z)"),
    ("vel", 3, "m/s", "hull CG velocity, world"),
    ("omega", 3, "rad/s", "hull angular velocity, body frame"),
    ("q", N_WHEELS_ALL, "rad | m", "wheel coordinates [side, wheel]: arm angle / tensioner travel"),
    ("qd", N_WHEELS_ALL, "rad/s | m/s", "their rates"),
    ("sprocket_angle", N_SIDES, "rad", "sprocket angle per side"),
    ("sprocket_speed", N_SIDES, "rad/s", "sprocket speed per side, positive drives forward"),
    ("act_force", N_ACT, "N", "actuator forces [side, station] (vertical at the wheel, + pushes the wheel down)"),
    ("drive_int", N_SIDES, "rad", "speed driver integrators"),
    ("hold_int", 1, "m", "dynamometer integrator (scenarios that hold the hull speed)"),
    ("time", 1, "s", "simulated time"),
    ("u", N_SIDES * N_SPANS * N_INTERIOR, "m", "catenary offsets [side, span, node] along the span normal"),
    ("j", N_SIDES * N_NODES * 2, "m", "shear displacement [side, node, (along track, lateral)]"),
    ("ps_prev", N_SIDES * N_NODES, "Pa", "elastic-plastic pressure of each node at the previous substep "
                                         "(the damping's elastic rate) [side, node]"),
    ("rut_carry", N_SIDES * N_NODES, "m", "the multi-pass rut under each node at the last substep, its own "
                                          "plastic sinkage included (carried with the ground under the hull "
                                          "at the next: the soil a node compacted a substep ago; NO_RECORD "
                                          "after placing or replacing the memory) [side, node]"),
    ("iso_z", N_AXES * N_BIQUAD * 2, "-", "ISO 2631 filter states [axis, biquad, 2]"),
    ("cushion_z", 2, "m/s^2", "seat cushion filter state (one biquad; stays 0 with the seat cushion off)"),
    ("loop_len", N_SIDES, "m", "the loop's kinematic length (vertex chords, front and top runs) at the last "
                                "substep (0: none yet), for the recoil damper"),
    ("span_dT", N_SIDES * N_SPANS, "N", "each span's mean tension less the loop's mean tension at the last "
                                       "substep (the ground shear's tension gradient) [side, span]"),
])

CMD = Layout("cmd", [
    ("act", N_ACT, "-", "actuator force commands [side, station] as fractions of each vehicle's limit "
                        "(the kernel clips to [-1, 1] and scales by params f_act_max)"),
    ("speed", 1, "m/s", "target forward speed"),
    ("yaw_rate", 1, "rad/s", "target yaw rate (differential sprocket speeds)"),
    ("mode", 1, "-", "0 speed PI on the sprockets, 1 PI limited by the engine map, 2 prescribed sprocket "
                     "speed, 3 free sprockets (towed, zero torque)"),
    ("hold", 1, "-", "1: a dynamometer holds the hull's forward speed at `speed` (scenarios)"),
    ("sprocket", 1, "rad/s", "prescribed sprocket speed for mode 2"),
    ("lift", 1, "N", "vertical force on the hull CG (a crane; scenarios lower the vehicle with it)"),
])
MODE_SPEED_PI, MODE_ENGINE, MODE_PRESCRIBED, MODE_FREE = 0, 1, 2, 3

OUT = Layout("out", [
    ("status", 1, "-", "bit 0 diverged, bit 1 left the terrain map, bit 2 multi-pass pool full, "
                       "bit 3 a span solve did not converge"),
    ("seat_acc", 3, "m/s^2", "acceleration of the seat point, hull frame, without gravity"),
    ("comfort_az", 1, "m/s^2", "vertical acceleration at the comfort point, the Wk filter's input: seat_acc z "
                               "(the floor) or, with the seat cushion on, the cushion's (occupant interface)"),
    ("hull_acc", 3, "m/s^2", "CG acceleration, world"),
    ("alpha", 3, "rad/s^2", "angular acceleration, body"),
    ("euler", 3, "rad", "roll, pitch, yaw (ZYX)"),
    ("stroke", N_WHEELS_ALL, "m", "wheel stroke, + bump"),
    ("stroke_rate", N_WHEELS_ALL, "m/s", "wheel stroke rate"),
    ("wheel_load", N_WHEELS_ALL, "N", "vertical (world) force of the track on each wheel"),
    ("ground_force", 3, "N", "sum of all soil forces on the vehicle, world"),
    ("thrust", N_SIDES, "N", "gross tractive effort from shear along the heading per side"),
    ("normal_drag", N_SIDES, "N", "horizontal resistance from normal pressure per side (compaction)"),
    ("hold_force", 1, "N", "dynamometer force along the heading"),
    ("tension", N_SIDES, "N", "track tension per side"),
    ("tension_runs", N_SIDES * 2, "N", "tension of the front run where it enters the sprocket and of the top run "
                                       "[side, (front, top)]: they differ by the ground shear along the belt"),
    ("contact_length", N_SIDES, "m", "length of track in contact per side"),
    ("sinkage_mean", N_SIDES, "m", "mean sinkage below the original surface over the bottom run (first to "
                                   "last road wheel, 0 where the track is above the surface) per side"),
    ("sinkage_max", N_SIDES, "m", "largest sinkage per side"),
    ("drive_torque", N_SIDES, "N m", "sprocket torque"),
    ("stop_force", 1, "N", "sum of bump/rebound stop forces this step"),
    ("act_power", 1, "W", "sum |F v| of the actuators"),
    ("forward_speed", 1, "m/s", "hull speed along the heading"),
    # accumulated over the substeps of one kernel call (one control step), not cleared per substep:
    ("iso_aw", N_AXES, "m/s^2 | rad/s^2", "ISO-weighted seat acceleration at the last substep: x, y (Wd), "
                                          "z (Wk), roll, pitch, yaw (We)"),
    ("iso_ms", N_AXES, "(m/s^2)^2", "mean of the squared weighted values over the call"),
    ("iso_q4", N_AXES, "m^4/s^7", "sum of aw^4 dt over the call (for VDV)"),
    ("iso_peak", N_AXES, "m/s^2", "max |aw| over the call"),
    ("act_energy", 1, "J", "sum |F v| dt of the actuators over the call"),
    ("stop_impulse", 1, "N s", "sum of stop forces dt over the call"),
    ("call_time", 1, "s", "simulated time of the call"),
    ("span_residual", 1, "N", "largest residual of a span equilibrium (per node) over the call"),
    ("span_iters", 1, "-", "Newton iterations of the span solves, summed over spans and substeps"),
    ("span_unconverged", 1, "-", "span solves that missed the tolerance within the iteration cap"),
])
N_STATE = STATE.size
N_CMD = CMD.size
N_OUT = OUT.size
# the starts as module constants for kernels (``st[ST.q + k]``, ``out[OT.euler]``, ``cmd[CM.act + i]``)
ST = STATE.at
OT = OUT.at
CM = CMD.at
FIRST_ACCUMULATOR = OUT.at.iso_aw   # outputs from here on persist over the substeps of a call
STATUS_DIVERGED = 1
STATUS_OFF_MAP = 2
STATUS_STATE_FULL = 4   # the multi-pass state pool was full: some rut writes were dropped (the owner grows it)
STATUS_UNCONVERGED = 8  # a span equilibrium missed its tolerance within the iteration cap

# rows of the per-node block ``nodes[row, node]`` the kernel fills for each side (N_NODES columns)
NODE = Layout("node", [
    ("hf", 1, "m", "half length of the segment ahead of the node (toward the sprocket)"),
    ("hr", 1, "m", "half length of the segment behind the node"),
    ("delta", 1, "m", "sinkage below the original surface"),
    ("p", 1, "Pa", "normal pressure (elastic-plastic plus damping)"),
    ("ps", 1, "Pa", "elastic-plastic (static) pressure: the multi-pass state's and the unloading's"),
    ("yld", 1, "-", "1.0 where the soil yields (virgin loading)"),
    ("soil", 1, "-", "soil index at the node (-1 off the map)"),
    ("ddu", 1, "-", "d sinkage / d catenary offset (negative: lifting the line reduces sinkage)"),
    ("rut", 1, "m", "plastic sinkage already in the multi-pass state"),
    ("rut_cr", 1, "m", "the rut the soil now under the node had a substep before (``rut_carry`` carried "
                       "with the ground by the hull's speed over it); soil nodes, also above the surface"),
    ("n_exp", 1, "-", "Bekker exponent n"),
    ("k_eq", 1, "Pa/m^n", "Bekker modulus k_c/b + k_phi (times the node's scatter)"),
    ("k_u", 1, "Pa/m", "reload-line stiffness: Wong's k_0 + A_u z_u at the node's rut (a pad: its penalty)"),
    ("rigid", 1, "-", "1.0 on a rigid surface"),
    ("damp", 1, "Pa s/m", "soil damping"),
    ("coh", 1, "Pa", "cohesion c"),
    ("tan_phi", 1, "-", "tangent of the friction angle"),
    ("k_shear", 1, "m", "Janosi-Hanamoto shear deformation modulus K"),
    ("ps_prev", 1, "Pa", "elastic-plastic pressure the belt at the node had a substep before (the previous "
                         "substep's, carried along the belt by v_belt dt): the damping's elastic rate"),
    ("pl", 1, "Pa", "elastic-plastic pressure lumped over the node's bearing halves (span interiors: a clipped "
                    "half's line mean; else ps)"),
    ("w_front", 1, "-", "pressure-bearing fraction of the half segment ahead"),
    ("w_rear", 1, "-", "pressure-bearing fraction of the half segment behind"),
    ("w_span", 1, "-", "mean of the two (the catenary's lumped force)"),
    ("u_max", 1, "m", "span interior: the largest offset, where the node meets a wheel's shoe or arc"),
    ("u_owner", 1, "-", "which wheel sets u_max: 0 the span's front wheel, 1 its rear wheel"),
    ("clip", 1, "-", "span interior: 1 its front half starts at the front wheel's patch edge, 2 its rear half "
                     "at the rear wheel's, 3 both (the node itself outside the patch)"),
    ("d_edge_f", 1, "m", "span interior whose front half a wheel's patch clips: sinkage at the patch's edge"),
    ("d_edge_r", 1, "m", "the same for the rear half"),
    ("gnx", 1, "-", "rigid surface normal, world x"),
    ("gny", 1, "-", "rigid surface normal, world y"),
    ("gnz", 1, "-", "rigid surface normal, world z"),
    ("x", 1, "m", "node position, hull frame x"),
    ("z", 1, "m", "node position, hull frame z"),
    ("fl", 1, "N", "the ground's shear force on the belt at the node along the belt tangent (front -> rear): "
                   "it changes the track tension from node to node (the tight side)"),
    ("tseg", 1, "N", "tension of the segment behind the node (toward the rear; the last: the top run's)"),
    ("k_u0", 1, "Pa/m", "Wong's k_0: the reload stiffness of virgin soil (k_u = k_0 + A_u z_u)"),
    ("a_u", 1, "Pa/m^2", "Wong's A_u: growth of the reload stiffness with the largest sinkage z_u"),
    ("j_rep", 1, "-", "repetitive shear: the ratio over which the soil's residual shear displacement is regained "
                      "(soil.repeated_shear; 0: no shear memory, e.g. rigid ground)"),
])
NR = NODE.at            # row index of each quantity
N_NODE_ROWS = NODE.size

# one vehicle's work buffer: the accumulators before ``nodes`` are zeroed each substep, the per-node block
# is written before it is read
# the simulator options the kernels read (``Simulator(..., soil_functions=)``): a float64 vector
OPT_LUT = 0           # 1.0: Bekker powers and exp(-x) from the lookup tables (``sim.lut``); 0.0: libm (exact)
N_OPTS = 4            # room for more

WORK = Layout("work", [
    ("R", 9, "-", "body->world rotation (3, 3)"),
    ("cx", N_WHEELS_ALL, "m", "wheel centre, hull frame x"),
    ("cz", N_WHEELS_ALL, "m", "wheel centre, hull frame z"),
    ("dx", N_WHEELS_ALL, "m/(rad|m)", "d centre x / dq"),
    ("dz", N_WHEELS_ALL, "m/(rad|m)", "d centre z / dq"),
    ("ddx", N_WHEELS_ALL, "m/rad^2", "d2 centre x / dq2"),
    ("ddz", N_WHEELS_ALL, "m/rad^2", "d2 centre z / dq2"),
    ("Q", N_WHEELS_ALL, "N m | N", "generalized suspension force on each wheel coordinate"),
    ("Fw", N_WHEELS_ALL * 3, "N", "world force on each wheel (10, 3)"),
    ("run_z", N_WHEELS_ALL, "N", "vertical pull of the front and top runs on wheels 0 and 4"),
    ("Fh", 3, "N", "world force on the hull at the CG"),
    ("Th", 3, "N m", "body torque on the hull"),
    ("tmp3", 3, "-", "scratch 3-vector"),
    ("u4", N_INTERIOR, "m", "one span's offsets"),
    ("sink_tot", N_SIDES, "m^2", "positive sinkage times node length over the bottom run"),
    ("wsum", N_SIDES, "m", "bearing length"),
    ("sink_w", N_SIDES, "m", "length of the bottom run (its nodes on the map)"),
    ("sink_max", N_SIDES, "m", "largest sinkage"),
    ("belt_force", N_SIDES, "N", "shear force of the ground along the belt"),
    ("v_belt", N_SIDES, "m/s", "belt speed"),
    ("ds_span", N_SPANS, "m", "segment length of each span"),
    ("mx", N_SPANS, "-", "span normal, hull x"),
    ("mz", N_SPANS, "-", "span normal, hull z"),
    ("wdot", N_SIDES, "rad/s^2", "sprocket acceleration"),
    ("M", 36, "kg | kg m | kg m^2", "hull mass matrix with the wheels eliminated (6, 6)"),
    ("rhs", 6, "N | N m", "its right-hand side; the hull accelerations after the solve"),
    ("Pm", 9, "-", "projector off a wheel's path (3, 3)"),
    ("Sk", 9, "m", "skew matrix of a wheel position (3, 3)"),
    ("SP", 9, "m", "Sk Pm (3, 3)"),
    ("uv", 3, "-", "unit path direction of a wheel"),
    ("fb", 3, "N", "body force on a wheel"),
    ("bb", 3, "m/s^2", "bias acceleration of a wheel"),
    ("wr", N_WHEELS_ALL * 3, "m", "wheel positions, body (10, 3)"),
    ("wu", N_WHEELS_ALL * 3, "-", "unit path directions (10, 3)"),
    ("wb", N_WHEELS_ALL * 3, "m/s^2", "bias accelerations (10, 3)"),
    ("wg", N_WHEELS_ALL, "m/s^2", "free path acceleration of each wheel"),
    ("wl", N_WHEELS_ALL, "m/(rad|m)", "|dc/dq|"),
    ("qdd", N_WHEELS_ALL, "rad/s^2 | m/s^2", "wheel coordinate accelerations"),
    ("scr", 8 * N_INTERIOR, "-", "scratch of the span solver"),
    ("nodes", NODE.size * N_NODES, "-", "per-node block (NODE rows, N_NODES columns), not zeroed"),
])
W = WORK.at
WN = WORK.n
N_WORK = WORK.size
