#!/usr/bin/env python3
"""Writes scenes/motions/*.ron: snug's keyframed motions from published joint-angle curves.

Run from the repository root: python3 tools/make_motions.py
Sources and conventions: docs/motions.md.

Sign conventions of the rig (snug-rig Track, Euler angles in the parent's world-aligned
frame, +X the figure's left, +Y up, +Z forward):
  hip / shoulder flexion (limb forward)  = rotation about X by -angle
  knee flexion (shank back)              = rotation about X by +angle
  ankle dorsiflexion (toes up)           = rotation about X by -angle
  trunk / pelvis forward lean            = rotation about X by +angle
  left arm abduction (arm out and up)    = rotation about Z by +angle (right arm: -angle)
  elbow flexion: Hinge angles (anatomical angle between upper arm and forearm)
"""
import math, os

# Walking, right leg, degrees at % of the gait cycle (0 = right heel strike), read from the
# normative adult curves of Winter (1991) and Perry & Burnfield (2010).
WALK_HIP = [(0, 30), (10, 27), (20, 20), (30, 10), (40, 2), (50, -8), (60, -2), (65, 5),
            (73, 20), (80, 28), (90, 33)]
WALK_KNEE = [(0, 5), (10, 18), (20, 15), (30, 8), (40, 5), (50, 10), (60, 35), (65, 50),
             (73, 62), (80, 50), (90, 20)]
WALK_ANKLE = [(0, 0), (10, -5), (20, 2), (30, 6), (40, 9), (50, 8), (60, -12), (65, -16),
              (73, -8), (80, 0), (90, 2)]
# Running at about 3 m/s (Novacheck 1998, Gait & Posture 7:77-95): stance 0-39 %.
RUN_HIP = [(0, 35), (10, 28), (20, 15), (30, 2), (39, -8), (50, 5), (60, 25), (70, 40),
           (80, 47), (90, 42)]
RUN_KNEE = [(0, 20), (10, 35), (20, 42), (30, 30), (39, 18), (50, 45), (60, 80), (70, 95),
            (80, 80), (90, 40)]
RUN_ANKLE = [(0, 5), (10, 15), (20, 20), (30, 5), (39, -22), (50, -12), (60, 0), (70, 5),
             (80, 5), (90, 3)]


def shift(curve, by):
    """The same curve for the other side, half a cycle later."""
    return sorted(((p + by) % 100, v) for p, v in curve)


def keys(curve, axis, sign):
    out = []
    for p, v in curve:
        a = [0.0, 0.0, 0.0]
        a[axis] = float(round(sign * v, 3))
        out.append((p / 100.0, a))
    return out


def cosine(amp, phase0, cycles, n, axis, offset=0.0):
    """amp·cos(2π·cycles·(φ − phase0)) + offset at n keys."""
    out = []
    for i in range(n):
        p = i / n
        a = [0.0, 0.0, 0.0]
        a[axis] = float(round(offset + amp * math.cos(2 * math.pi * cycles * (p - phase0)), 4))
        out.append((p, a))
    return out


def fmt_track(bone, ks, hinge=False):
    body = ", ".join(f"({p:.4f}, ({a[0]}, {a[1]}, {a[2]}))" for p, a in ks)
    ang = "angles: Hinge, " if hinge else ""
    return f'        Track(bone: "{bone}", {ang}keys: [{body}]),'


def write(name, header, duration, looped, ramp, tracks, root):
    lines = [f"// {l}" if l else "//" for l in header.strip().splitlines()]
    lines.append("// Written by tools/make_motions.py; sources and conventions: docs/motions.md.")
    lines.append("Keyframes(")
    lines.append(f"    duration: {duration},")
    lines.append(f"    looped: {'true' if looped else 'false'},")
    lines.append(f"    ramp: {ramp},")
    lines.append("    tracks: [")
    lines.extend(tracks)
    lines.append("    ],")
    body = ", ".join(f"({p:.4f}, ({a[0]}, {a[1]}, {a[2]}))" for p, a in root)
    lines.append(f"    root: [{body}],")
    lines.append(")")
    os.makedirs("scenes/motions", exist_ok=True)
    with open(f"scenes/motions/{name}.ron", "w") as f:
        f.write("\n".join(lines) + "\n")


def gait(name, header, duration, hip, knee, ankle, bounce, bounce_phase, pelvis_turn,
         shoulder_swing, elbow_mean, elbow_swing, lean):
    t = []
    for side, by in (("r", 0), ("l", 50)):
        t.append(fmt_track(f"thigh_{side}", keys(shift(hip, by), 0, -1)))
        t.append(fmt_track(f"calf_{side}", keys(shift(knee, by), 0, +1)))
        t.append(fmt_track(f"foot_{side}", keys(shift(ankle, by), 0, -1)))
    # pelvis: forward lean plus a turn about Y, the right hip forward at right heel strike
    pel = cosine(pelvis_turn, 0.0, 1, 8, 1)
    for p, a in pel:
        a[0] = float(lean)
    t.append(fmt_track("pelvis", pel))
    # trunk counter-rotation
    t.append(fmt_track("spine_03", cosine(-pelvis_turn, 0.0, 1, 8, 1)))
    # arms swing against the leg of their side: the right arm is forward at left heel strike
    for side, ph in (("r", 0.5), ("l", 0.0)):
        t.append(fmt_track(f"upperarm_{side}", cosine(-shoulder_swing, ph, 1, 8, 0)))
        t.append(fmt_track(f"lowerarm_{side}",
                           cosine(elbow_swing, ph, 1, 8, 0, offset=elbow_mean), hinge=True))
    root = cosine(bounce, bounce_phase, 2, 16, 1)
    write(name, header, duration, True, 0.6, t, root)


gait("walk", """
Walking on a treadmill at about 1.4 m/s, 105 steps/min (a stride of 1.143 s).
Hip, knee, ankle: normative adult curves (Winter 1991; Perry and Burnfield 2010).
Trunk: vertical excursion 4 cm peak to peak, highest at mid-stance (Orendurff et al. 2004).
Pelvis turn ±4°, arm swing ±15°, elbows 30–45° (Murray et al. 1967; Collins et al. 2009).
""", 1.143, WALK_HIP, WALK_KNEE, WALK_ANKLE, 0.02, 0.30, 4.0, 15.0, 38.0, 7.0, 0.0)

gait("run", """
Running on a treadmill at about 10 km/h, 165 steps/min (a stride of 0.727 s).
Hip, knee, ankle: running at about 3 m/s (Novacheck 1998).
Trunk: vertical excursion 8 cm peak to peak, lowest at mid-stance and highest in flight
(Cavagna et al. 1976; Novacheck 1998). Forward lean 6°, pelvis turn ±6°, arm swing ±30°,
elbows bent about 90° (Hinrichs 1987).
""", 0.727, RUN_HIP, RUN_KNEE, RUN_ANKLE, 0.04, 0.45, 6.0, 30.0, 90.0, 12.0, 6.0)

# Arm raise: both arms from the A-pose to overhead (shoulder abduction about 170° from arms at
# the sides: 105° at the shoulder and 20° of clavicle elevation on top of the A-pose's 45°,
# scapulohumeral rhythm of about 2:1 after Inman et al. 1944), held, and lowered.
raise_keys = [(0.0, 0.0), (0.35, 1.0), (0.65, 1.0), (1.0, 0.0)]
t = []
for side, s in (("l", 1), ("r", -1)):
    t.append(fmt_track(f"clavicle_{side}", [(p, [0.0, 0.0, float(round(s * 20 * f, 3))]) for p, f in raise_keys]))
    t.append(fmt_track(f"upperarm_{side}", [(p, [0.0, 0.0, float(round(s * 105 * f, 3))]) for p, f in raise_keys]))
write("arm-raise", """
Both arms raised from the A-pose to overhead in 1.4 s, held for 1.2 s, lowered in 1.4 s.
Shoulder abduction of about 170° from arms at the sides (Inman et al. 1944).
""", 4.0, False, 0.3, t, [])

# Deep squat, feet planted: thighs to horizontal (90° from vertical, hip flexion 115° against a
# pelvis tilted 25° forward), knees 120°, ankles 30° dorsiflexion (Hemmerich et al. 2006;
# Escamilla 2001). The root drops and moves back so that the ankles stay put: for thigh and
# shank of 0.38 m the hip ends 0.33 m above the ankle and 0.19 m behind it.
squat = [(0.0, 0.0), (0.4, 1.0), (0.6, 1.0), (1.0, 0.0)]
t = []
for side in ("l", "r"):
    t.append(fmt_track(f"thigh_{side}", [(p, [float(round(-115 * f, 3)), 0.0, 0.0]) for p, f in squat]))
    t.append(fmt_track(f"calf_{side}", [(p, [float(round(120 * f, 3)), 0.0, 0.0]) for p, f in squat]))
    t.append(fmt_track(f"foot_{side}", [(p, [float(round(-30 * f, 3)), 0.0, 0.0]) for p, f in squat]))
    t.append(fmt_track(f"upperarm_{side}", [(p, [float(round(-70 * f, 3)), 0.0, 0.0]) for p, f in squat]))
t.append(fmt_track("pelvis", [(p, [float(round(25 * f, 3)), 0.0, 0.0]) for p, f in squat]))
t.append(fmt_track("spine_02", [(p, [float(round(-10 * f, 3)), 0.0, 0.0]) for p, f in squat]))
root = [(p, [0.0, float(round(-0.43 * f, 4)), float(round(-0.19 * f, 4))]) for p, f in squat]
write("squat", """
A deep squat with the feet planted: down in 1.6 s, held 0.8 s, up in 1.6 s.
Hips 115° against a pelvis tilted 25° forward, knees 120°, ankles 30° dorsiflexion
(Hemmerich et al. 2006; Escamilla 2001).
""", 4.0, False, 0.3, t, root)
