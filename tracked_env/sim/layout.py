"""Named index ranges of the per-vehicle state, command and output vectors (batch first: ``[n_envs, N]``).

Wheels are numbered per side front to rear: 0..3 the torsion-bar road wheels, 4 the rear road wheel on the
tensioner; side 0 is left (+y), side 1 right (-y).  The generalized wheel coordinate ``q`` is the arm angle
[rad] (below the rearward horizontal) for wheels 0..3 and the tensioner travel [m] (positive = rearward and
down along the tensioner, tightening the track) for wheel 4.

Track nodes per side run front to rear: node 0 is the sprocket's lowest point, nodes 0..5 the straight front
run down to the first road wheel, then four spans of 6 nodes each (shared end nodes are the wheel vertices
5, 10, 15, 20, 25).  Node ``5 + 5 w`` is the vertex of wheel w.  Nodes 26 and 27 lie on the track's wrap
round the rear wheel (30 and 60 deg behind its lowest point): the entry into the soil when reversing.
"""
N_SIDES = 2
N_WHEELS = 5           # per side
N_ARMS = 4             # torsion-bar wheels per side
N_SPANS = 4            # catenary spans per side
N_PER_SPAN = 6         # x_i = i L / 5, i = 0..5
N_NODES = 28           # per side: 26 on the front run and the spans, 2 on the rear wheel's wrap
N_REAR_WRAP = 2        # nodes at 30 and 60 deg behind the rear wheel's lowest point
N_INTERIOR = 4         # unknown offsets per span


def vertex_node(w: int) -> int:
    return 5 + 5 * w


# ---- state ------------------------------------------------------------------------------------------
_STATE = [
    ("pos", 3),        # hull CG position, world [m]
    ("quat", 4),       # hull orientation, body->world, (w, x, y, z)
    ("vel", 3),        # hull CG velocity, world [m/s]
    ("omega", 3),      # hull angular velocity, body frame [rad/s]
    ("q", 10),         # wheel coordinates [side*5 + wheel]: arm angle [rad] / tensioner travel [m]
    ("qd", 10),        # their rates
    ("sprocket_angle", 2),  # [rad]
    ("sprocket_speed", 2),  # [rad/s], positive drives forward
    ("act_force", 8),  # actuator forces [N] (vertical at the wheel, + pushes the wheel down)
    ("drive_int", 2),  # speed driver integrators [rad]
    ("hold_int", 1),   # dynamometer integrator (scenarios that hold the hull speed) [m]
    ("time", 1),       # [s]
    ("u", 32),         # catenary offsets [side, span, 4] along the span normal [m]
    ("j", 2 * N_NODES * 2),      # shear displacement [side, node, (along track, lateral)] [m]
    ("delta_prev", 2 * N_NODES),  # previous sinkage of each node [side, node] [m]
    ("iso_z", 48),     # ISO 2631 filter states [axis (x, y, z, roll, pitch, yaw), biquad 4, 2]
]
def slices(fields) -> tuple[dict[str, slice], int]:
    """Consecutive named slices of (name, size) fields, and the total size."""
    out, o = {}, 0
    for name, size in fields:
        out[name] = slice(o, o + size)
        o += size
    return out, o


S, N_STATE = slices(_STATE)
S_POS = S["pos"].start
S_QUAT = S["quat"].start
S_VEL = S["vel"].start
S_OMEGA = S["omega"].start
S_Q = S["q"].start
S_QD = S["qd"].start
S_SPA = S["sprocket_angle"].start
S_SPW = S["sprocket_speed"].start
S_ACT = S["act_force"].start
S_DRV = S["drive_int"].start
S_HOLD = S["hold_int"].start
S_TIME = S["time"].start
S_U = S["u"].start
S_J = S["j"].start
S_DPREV = S["delta_prev"].start

# ---- commands ---------------------------------------------------------------------------------------
C_ACT = 0          # 8 actuator force commands [N], order side*4 + station
C_SPEED = 8        # target forward speed [m/s]
C_YAWRATE = 9      # target yaw rate [rad/s] (differential sprocket speeds)
C_MODE = 10        # 0 speed PI on the sprockets, 1 PI limited by the engine map, 2 prescribed sprocket
                   # speed C_SPROCKET, 3 free sprockets (towed, zero torque)
C_HOLD = 11        # 1: a dynamometer holds the hull's forward speed at C_SPEED (scenarios)
C_SPROCKET = 12    # prescribed sprocket speed [rad/s] for mode 2
C_LIFT = 13        # vertical force on the hull CG [N] (a crane; scenarios lower the vehicle with it)
N_CMD = 14
MODE_SPEED_PI, MODE_ENGINE, MODE_PRESCRIBED, MODE_FREE = 0, 1, 2, 3

# ---- outputs ----------------------------------------------------------------------------------------
_OUT = [
    ("status", 1),          # bit 0 diverged, bit 1 left the terrain map, bit 2 multi-pass pool full
    ("seat_acc", 3),        # acceleration of the seat point, hull frame, without gravity [m/s^2]
    ("hull_acc", 3),        # CG acceleration, world [m/s^2]
    ("alpha", 3),           # angular acceleration, body [rad/s^2]
    ("euler", 3),           # roll, pitch, yaw [rad] (ZYX)
    ("stroke", 10),         # wheel stroke, + bump [m]
    ("stroke_rate", 10),    # [m/s]
    ("wheel_load", 10),     # vertical (world) force of the track on each wheel [N]
    ("ground_force", 3),    # sum of all soil forces on the vehicle, world [N]
    ("thrust", 2),          # gross tractive effort from shear along the heading per side [N]
    ("normal_drag", 2),     # horizontal resistance from normal pressure per side (compaction) [N]
    ("hold_force", 1),      # dynamometer force along the heading [N]
    ("tension", 2),         # track tension per side [N]
    ("contact_length", 2),  # length of track in contact per side [m]
    ("sinkage_mean", 2),    # mean sinkage below the original surface of the contact per side [m]
    ("sinkage_max", 2),
    ("drive_torque", 2),    # sprocket torque [N m]
    ("stop_force", 1),      # sum of bump/rebound stop forces this step [N]
    ("act_power", 1),       # sum |F v| of the actuators [W]
    ("forward_speed", 1),   # hull speed along the heading [m/s]
    # accumulated over the substeps of one kernel call (one control step), not cleared per substep:
    ("iso_aw", 6),          # ISO-weighted seat acceleration at the last substep: x, y (Wd), z (Wk) [m/s^2],
                            # roll, pitch, yaw (We) [rad/s^2]
    ("iso_ms", 6),          # mean of the squared weighted values over the call
    ("iso_q4", 6),          # sum of aw^4 dt over the call (for VDV)
    ("iso_peak", 6),        # max |aw| over the call
    ("act_energy", 1),      # sum |F v| dt of the actuators over the call [J]
    ("stop_impulse", 1),    # sum of stop forces dt over the call [N s]
    ("call_time", 1),       # simulated time of the call [s]
]
O, N_OUT = slices(_OUT)
O_STATUS = O["status"].start
O_SEAT = O["seat_acc"].start
O_HACC = O["hull_acc"].start
O_ALPHA = O["alpha"].start
O_EULER = O["euler"].start
O_STROKE = O["stroke"].start
O_STROKE_RATE = O["stroke_rate"].start
O_WLOAD = O["wheel_load"].start
O_GF = O["ground_force"].start
O_THRUST = O["thrust"].start
O_NDRAG = O["normal_drag"].start
O_HOLDF = O["hold_force"].start
O_TENSION = O["tension"].start
O_CLEN = O["contact_length"].start
O_SINK = O["sinkage_mean"].start
O_SINKMAX = O["sinkage_max"].start
O_TORQUE = O["drive_torque"].start
O_STOPF = O["stop_force"].start
O_ACTP = O["act_power"].start
O_FWD = O["forward_speed"].start
O_ACC = O["iso_aw"].start     # first accumulator: outputs from here on persist over the substeps of a call
O_ISO_AW = O["iso_aw"].start
O_ISO_MS = O["iso_ms"].start
O_ISO_Q4 = O["iso_q4"].start
O_ISO_PEAK = O["iso_peak"].start
O_ACT_E = O["act_energy"].start
O_STOP_I = O["stop_impulse"].start
O_CALL_T = O["call_time"].start
S_ISO = S["iso_z"].start
STATUS_DIVERGED = 1
STATUS_OFF_MAP = 2
STATUS_STATE_FULL = 4   # the multi-pass state pool was full: some rut writes were dropped (the owner grows it)
