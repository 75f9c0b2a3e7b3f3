#!/bin/sh
# The analogues of the paper's figures 6-10 (section 4), a damping sweep of the first
# coupled mode and the support design study's front (torsion design), for the reference
# drive (the built-in plant), as PNGs in docs/figures/.
# Every curve comes from a `torsion simulate` run at --rate 1000 (default step 5e-4 s) or
# from `torsion eigen --operating nominal --json`; the data are kept as CSVs in build/figures/.
#
# usage: scripts/figures.sh        (from the repository root, after `make`; `make docs`
#                                   builds, installs gnuplot if missing, then runs this)
# needs: build/torsion, gnuplot (pngcairo terminal if there, else png), python3.
#
# Normalisation: every torque is divided by M_n = 143 N m, the rated torque at the motor
# shaft. The retarding (load) torque acts on the tool, so it is first reduced to the motor
# shaft (divided by the gear ratio 4.25); the output-shaft torque is not reduced, so in
# steady state it sits near 4.25 (as in the paper, where its peaks reach ~15 M_n).
# Speeds: motor speed on the left axis, tool speed on the right axis, whose scale is the
# left one divided by 4.25, so the two curves overlay where the drive turns as a rigid body.
set -eu

TORSION=${TORSION:-build/torsion}
DATA=build/figures
OUT=docs/figures
RATE=1000
EPS=3.947          # semi-active epsilon that `torsion validate` found best
CBEST=1125         # the paper's optimal constant damping, N s/m per actuator
MN=143             # rated torque at the motor shaft, N m
KAPPA=4.25         # gear ratio

[ -x "$TORSION" ] || { echo "figures.sh: $TORSION not found; run make first" >&2; exit 1; }
command -v gnuplot >/dev/null 2>&1 || { echo "figures.sh: gnuplot missing; run scripts/deps.sh docs" >&2; exit 1; }
command -v python3 >/dev/null 2>&1 || { echo "figures.sh: python3 missing; run scripts/deps.sh docs" >&2; exit 1; }
mkdir -p "$DATA" "$OUT"

# sim NAME ARGS...: one simulate run into build/figures/NAME.csv
sim() {
  name=$1; shift
  "$TORSION" simulate --rate "$RATE" "$@" --out "$DATA/$name.csv" 2>"$DATA/$name.log"
  echo "$DATA/$name.csv"
}

PASSIVE="--housing rigid --damping off"
CONST="--housing elastic --damping constant:$CBEST"
SEMI="--housing elastic --damping semi-active --epsilon $EPS"
K1="--k 1 --a 1 --duration 5"
KR="--k 0.425 --a 1 --duration 8"
# shellcheck disable=SC2086
{
  sim passive_k1     $PASSIVE $K1
  sim passive_k0425  $PASSIVE $KR
  sim constant_k1    $CONST $K1
  sim constant_k0425 $CONST $KR
  sim semi_k1        $SEMI $K1
  sim semi_k0425     $SEMI $KR
}

# damping sweep: first mode above 1 Hz of the linearised coupled model at the nominal point
python3 - "$TORSION" "$DATA/damping_sweep.csv" "$DATA/damping_sweep_rigid.csv" <<'EOF'
import json, subprocess, sys
torsion, out, out_rigid = sys.argv[1:4]

def first_mode(*args):
    r = subprocess.run([torsion, "eigen", "--operating", "nominal", "--json", *args],
                       capture_output=True, text=True, check=True)
    d = json.loads(r.stdout)
    m = next(m for m in d["modes"] if m["frequency_hz"] > 1.0)
    if not m["converged"]:  # eigen flags a non-resonant mode it could not converge
        sys.exit(f"figures.sh: damping sweep: {args}: first mode above 1 Hz not converged: {m}")
    return d["damping_Nspm"], m

with open(out, "w") as f:
    f.write("c_Nspm,frequency_hz,damping_ratio,housing_participation\n")
    for i in range(41):
        cc, m = first_mode("--damping-c", repr(125.0 * i))
        f.write(f"{cc:g},{m['frequency_hz']:.6f},{m['damping_ratio']:.6f},{m['housing_participation']:.6f}\n")
with open(out_rigid, "w") as f:
    _, m = first_mode("--housing", "rigid")
    f.write("frequency_hz,damping_ratio,housing_participation\n")
    f.write(f"{m['frequency_hz']:.6f},{m['damping_ratio']:.6f},{m['housing_participation']:.6f}\n")
EOF
echo "$DATA/damping_sweep.csv"
echo "$DATA/damping_sweep_rigid.csv"
# the support design study (docs/design.md, docs/validation.md section 6): every point as CSV
"$TORSION" design --law both --k0 1000:7900:10 --csv "$DATA/design.csv" >"$DATA/design.txt"
echo "$DATA/design.csv"

RIGID_ZETA=$(sed -n 2p "$DATA/damping_sweep_rigid.csv" | cut -d, -f2)
RIGID_F=$(sed -n 2p "$DATA/damping_sweep_rigid.csv" | cut -d, -f1)

if gnuplot -e 'set terminal pngcairo' >/dev/null 2>&1; then
  TERM_SPEC='pngcairo enhanced font "sans,10" linewidth 1.2'
else
  TERM_SPEC='png enhanced'
fi

W=900 H=520   # size of one panel; a figure of n stacked panels is W x n*H

# plot FILE ROWS: runs the gnuplot body on stdin into docs/figures/FILE, ROWS panels high
plot() {
  file=$1 rows=$2
  {
    cat <<EOF
set terminal $TERM_SPEC size $W,$((rows * H))
set output "$OUT/$file"
set encoding utf8
set datafile separator ","
MN = $MN.0
KAPPA = $KAPPA
set grid lc rgb "#dddddd"
set key top right box opaque samplen 2.5 spacing 1.1
# headroom above the curves for the key
set offsets 0, 0, graph 0.22, 0
set lmargin 10
set xlabel "time t [s]"
set style line 1 lc rgb "#000000" lw 1.2
set style line 2 lc rgb "#d62728" lw 1.2
set style line 3 lc rgb "#1f60c0" lw 1.2
set style line 8 lc rgb "#a8a8a8" lw 1.2
set style line 9 lc rgb "#cfcfcf" lw 1.2
EOF
    cat
  } | gnuplot
  echo "$OUT/$file"
}

# gnuplot snippets shared by several figures
shafts() {  # shafts TITLE: panel title and the shaft-torque axis label
  cat <<EOF
set title "$1"
set ylabel "shaft torque / M_n [-]"
EOF
}
speeds() {  # speeds TITLE: motor speed (left) and tool speed (right, left / 4.25)
  cat <<EOF
set title "$1"
set ylabel "motor speed [rpm]"
set y2label "tool speed [rpm]"
set ytics nomirror
set yrange [0:2200]
set link y2 via y/KAPPA inverse y*KAPPA
set y2tics 50
set offsets 0, 0, 0, 0
EOF
}

D=$DATA
plot fig6_startup_passive.png 3 <<EOF
set multiplot layout 3,1 title "Fig. 6 analogue: passive drive (rigid housing, damping off), start-up with k = 1, a = 1" font ",12"
# same margins in every panel so that the time axes line up (panel b has a right axis)
set rmargin 10
set title "(a) motor and retarding torque"
set ylabel "torque / M_n [-]"
plot "$D/passive_k1.csv" using "t":(column("load_torque_Nm")/KAPPA/MN) with lines ls 8 title "retarding torque on the tool / (4.25 M_n)", \
     "" using "t":(column("motor_torque_Nm")/MN) with lines ls 1 title "motor torque / M_n"
$(speeds "(b) motor and tool speeds (tool speed on the right axis = left axis / 4.25)")
plot "$D/passive_k1.csv" using "t":"motor_speed_rpm" axes x1y1 with lines ls 1 title "motor speed (left axis)", \
     "" using "t":"tool_speed_rpm" axes x1y2 with lines ls 2 title "tool speed (right axis)"
unset y2label; unset y2tics; unset link y2; set ytics mirror; set autoscale y
set offsets 0, 0, graph 0.22, 0
$(shafts "(c) shaft torques at the two torque-meters")
plot "$D/passive_k1.csv" using "t":(column("shaft_out_torque_Nm")/MN) with lines ls 2 title "output shaft (gear - tool)", \
     "" using "t":(column("shaft_in_torque_Nm")/MN) with lines ls 1 title "input shaft (motor - gear)"
unset multiplot
EOF

plot fig7_resonant_passive.png 2 <<EOF
set multiplot layout 2,1 title "Fig. 7 analogue: passive drive (rigid housing, damping off), sub-harmonic resonance k = 0.425, a = 1" font ",12"
set title "(a) motor and retarding torque"
set ylabel "torque / M_n [-]"
plot "$D/passive_k0425.csv" using "t":(column("load_torque_Nm")/KAPPA/MN) with lines ls 8 title "retarding torque on the tool / (4.25 M_n)", \
     "" using "t":(column("motor_torque_Nm")/MN) with lines ls 1 title "motor torque / M_n"
$(shafts "(b) shaft torques at the two torque-meters")
plot "$D/passive_k0425.csv" using "t":(column("shaft_out_torque_Nm")/MN) with lines ls 2 title "output shaft (gear - tool)", \
     "" using "t":(column("shaft_in_torque_Nm")/MN) with lines ls 1 title "input shaft (motor - gear)"
unset multiplot
EOF

# controlled (ref = grey reference) vs reference: compare FIGFILE TITLE CTRL REF CTRLNAME REFNAME
compare() {
  plot "$1" 2 <<EOF
set multiplot layout 2,1 title "$2" font ",12"
$(shafts "(a) resonant operation, k = 0.425, a = 1")
plot "$D/${4}_k0425.csv" using "t":(column("shaft_out_torque_Nm")/MN) with lines ls 9 title "output shaft, $6", \
     "" using "t":(column("shaft_in_torque_Nm")/MN) with lines ls 8 title "input shaft, $6", \
     "$D/${3}_k0425.csv" using "t":(column("shaft_out_torque_Nm")/MN) with lines ls 2 title "output shaft, $5", \
     "" using "t":(column("shaft_in_torque_Nm")/MN) with lines ls 1 title "input shaft, $5"
$(shafts "(b) non-resonant operation, k = 1, a = 1")
plot "$D/${4}_k1.csv" using "t":(column("shaft_out_torque_Nm")/MN) with lines ls 9 title "output shaft, $6", \
     "" using "t":(column("shaft_in_torque_Nm")/MN) with lines ls 8 title "input shaft, $6", \
     "$D/${3}_k1.csv" using "t":(column("shaft_out_torque_Nm")/MN) with lines ls 2 title "output shaft, $5", \
     "" using "t":(column("shaft_in_torque_Nm")/MN) with lines ls 1 title "input shaft, $5"
unset multiplot
EOF
}
compare fig8_constant_damping.png \
  "Fig. 8 analogue: elastic housing, constant c = $CBEST N s/m per actuator (grey: passive, rigid housing)" \
  constant passive "c = $CBEST N s/m" "passive"
compare fig9_semi_active.png \
  "Fig. 9 analogue: elastic housing, semi-active control eq. (9), ε = $EPS (grey: constant c = $CBEST N s/m)" \
  semi constant "semi-active" "constant c = $CBEST"

plot fig10_speeds.png 2 <<EOF
set multiplot layout 2,1 title "Fig. 10 analogue: motor and tool speeds in resonant operation (k = 0.425, a = 1)" font ",12"
$(speeds "(a) passive: rigid housing, damping off (tool speed on the right axis = left axis / 4.25)")
plot "$D/passive_k0425.csv" using "t":"motor_speed_rpm" axes x1y1 with lines ls 1 title "motor speed (left axis)", \
     "" using "t":"tool_speed_rpm" axes x1y2 with lines ls 2 title "tool speed (right axis)"
set title "(b) semi-active: elastic housing, ε = $EPS (tool speed on the right axis = left axis / 4.25)"
plot "$D/semi_k0425.csv" using "t":"motor_speed_rpm" axes x1y1 with lines ls 1 title "motor speed (left axis)", \
     "" using "t":"tool_speed_rpm" axes x1y2 with lines ls 2 title "tool speed (right axis)"
unset multiplot
EOF

plot fig_damping_sweep.png 1 <<EOF
set title "First coupled mode (linearised at the nominal operating point) versus per-actuator damping c"
set xlabel "per-actuator damping c [N s/m]"
set ylabel "damping ratio ζ_1 [-]" tc rgb "#000000"
set y2label "housing participation [-]" tc rgb "#1f60c0"
set ytics nomirror
set y2tics tc rgb "#1f60c0"
set y2range [0:*]
set xrange [0:5000]
set key below box
set bmargin 7
set offsets 0, 0, 0, 0
set lmargin 10
set arrow from $CBEST, graph 0 to $CBEST, graph 1 nohead dt 3 lc rgb "#888888"
set label "c = $CBEST N s/m\n(paper's optimum)" at $CBEST, graph 0.5 offset 0.8,0 tc rgb "#666666"
plot "$D/damping_sweep.csv" using "c_Nspm":"damping_ratio" axes x1y1 with linespoints ls 1 pt 7 ps 0.6 title "damping ratio, elastic housing (left axis)", \
     "" using "c_Nspm":"housing_participation" axes x1y2 with linespoints ls 3 pt 5 ps 0.6 title "housing participation (right axis)", \
     $RIGID_ZETA axes x1y1 with lines ls 1 dt 2 title sprintf("damping ratio, rigid housing (%.3f at %.2f Hz; participation 0)", $RIGID_ZETA, $RIGID_F)
EOF

# design study: both reductions against the stroke, coloured by K0; the front ringed
# (the front is over three objectives, so a ringed point may sit below another in one panel)
design_panel() {  # design_panel TITLE COLUMN PAPER_PERCENT
  cat <<EOF
set title "$1"
set ylabel "reduction of J against the passive drive [%]"
set arrow from graph 0, first $3 to graph 1, first $3 nohead dt 2 lw 1.5 lc rgb "#d62728" front
set label "paper: $3 %" at graph 0.02, first $3 offset 0,0.7 tc rgb "#d62728" front
plot "$D/design.csv" using "stroke_mm":((strcol("law") eq "constant" && column("feasible") > 0) ? 100*column("$2") : NaN):"K0_Nmprad" \\
       with points pt 7 ps 0.8 lc palette title "constant c", \\
     "" using "stroke_mm":((strcol("law") eq "semi-active" && column("feasible") > 0) ? 100*column("$2") : NaN):"K0_Nmprad" \\
       with points pt 5 ps 0.8 lc palette title "semi-active (c_{base} 1125 N s/m, ε 0.5…8)", \\
     "" using "stroke_mm":(column("pareto") > 0 ? 100*column("$2") : NaN) \\
       with points pt 6 ps 1.4 lc rgb "#000000" title "Pareto front (resonant, start-up, stroke)"
unset arrow; unset label
EOF
}
plot fig_design_front.png 2 <<EOF
set multiplot layout 2,1 title "Housing-support design: torsion design --law both --k0 1000:7900:10 (colour: K0)" font ",12"
set xlabel "actuator stroke R |φ_R|_{max} over the start-up and the steady run [mm]"
set logscale cb
set cbrange [1000:7900]
set cbtics (1000, 2000, 4000, 7900)
set cblabel "K0 [N m/rad]"
set palette defined (0 "#2c7bb6", 1 "#abd9e9", 2 "#fdae61", 3 "#d7191c")
set key bottom right box opaque
set offsets 0, 0, 0, 0
$(design_panel "(a) resonant operation, k = 0.425 (steady state, 3..8 s)" reduction_resonant 41)
$(design_panel "(b) start-up, k = 1 (0..2 s)" reduction_startup 47)
unset multiplot
EOF
