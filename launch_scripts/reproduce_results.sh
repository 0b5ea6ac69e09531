#!/usr/bin/env bash
# Remake the shipped policies and their evaluation reports (more than 9 h on 2 CPU cores; less
# on a GPU with --device cuda). Each step can also be run alone; see README "Shipped
# policies". Outputs: runs/ (training), viewplan_ros/checkpoints/ (what ships).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
bash launch_scripts/setup.sh
source launch_scripts/env.sh
CK=viewplan_ros/checkpoints
REP=$CK/reports
# steps: all, train, nbv, demo, sl, evaluate (= coverage + roi + limits + cell), coverage, roi,
# limits, cell
STEP="${1:-all}"
# the state the reports made before 2026-12-21 were sent (then the CLI's default; now it is
# the tracker node's 2048): their commands keep it, so they remake the same figures
OLD="--state-points 512"
# this script remakes the reports it made before: evaluate, limits, plot and validate replace
# theirs (elsewhere they refuse an output that exists unless given --overwrite)
viewplan() {
  case "${1-}" in
    evaluate|limits|plot|validate) command viewplan "$@" --overwrite ;;
    *) command viewplan "$@" ;;
  esac
}
# the shared real meshes (validation only, never trained on), for every step that evaluates
MESHES="--mesh ../shared/meshes/featuretype.STL --mesh ../shared/meshes/idler_riser.STL \
  --mesh ../shared/meshes/plate_holes.STL --mesh ../shared/meshes/teapot.stl"

ship() {  # ship RUN NAME WHICH MODE: a run's best/ or final/ policy and its serving mode
  mkdir -p "$CK/$2"
  cp "runs/$1/$3/policy.pt" "runs/$1/$3/policy.yaml" "$CK/$2/"
  cp "runs/$1/config.yaml" "$CK/$2/config.yaml"
  cp "runs/$1/eval.csv" "$CK/$2/validation.csv"
  cp "runs/$1/training.json" "$CK/$2/training.json"
  echo "action_mode: $4  # chosen on validation motors (README, Shipped policies)" >> "$CK/$2/policy.yaml"
}

served() {  # served FROM TO KEY=VALUE...: a copy of the nbv network in folder FROM in runs/TO,
  # served with its policy.yaml's geometry KEY set to VALUE (YAML): serving choices only
  local from="$1" to="runs/$2"; shift 2
  mkdir -p "$to"
  cp "$from/policy.pt" "$to/"
  python - "$from/policy.yaml" "$to/policy.yaml" "$@" <<'PY'
import sys
import yaml
meta = yaml.safe_load(open(sys.argv[1]))
for item in sys.argv[3:]:
    key, value = item.split("=", 1)
    meta["geometry"][key] = yaml.safe_load(value)
open(sys.argv[2], "w").write(yaml.safe_dump(meta, sort_keys=False))
PY
}

per_family() {  # per_family OUT CMD...: CMD on the 20 test motors, 10 test parts and 8
  # shared meshes of the limits' episodes, into OUT_motors.json, OUT_parts.json, OUT_meshes.json
  local out="$1"; shift
  "$@" --motors 20 --episodes 20 --out "${out}_motors.json"
  "$@" --motors 0 --parts 10 --episodes 10 --out "${out}_parts.json"
  "$@" --motors 0 $MESHES --episodes 8 --out "${out}_meshes.json"
}

val_rois() {  # val_rois CHECKPOINT DIR TAG [150]: nbv on the validation RoIs (40 motors, 30
  # parts, n = 1 / 2 / 3) at the paper's size, with 150 also at 150 of 1,024, into DIR/*_TAG.json
  local ck="$1" dir="$2" tag="$3" small="${4:-}" n rv
  for n in 1 2 3; do
    rv="viewplan evaluate --task roi --n-rois $n --roi-points 150 --policy nbv --split val"
    rv="$rv --checkpoint $ck"
    $rv --gt-points 2048 --motors 40 --episodes 40 --out "$dir/paper_n${n}_motors_$tag.json"
    $rv --gt-points 2048 --motors 0 --parts 30 --episodes 30 \
      --out "$dir/paper_n${n}_parts_$tag.json"
    if [[ -n $small ]]; then
      $rv --motors 40 --episodes 40 --out "$dir/150_n${n}_motors_$tag.json"
      $rv --motors 0 --parts 30 --episodes 30 --out "$dir/150_n${n}_parts_$tag.json"
    fi
  done
}

ungated() {  # ungated [FROM TO]: the network without the surface input (served for RoIs, the
  # coverage network before) as it was served before the gate and the evidence,
  # runs/nbv_ungated (the ablations made then; README: Surface gate), or the network in FROM
  # so, in runs/TO
  served "${1:-$CK/nbv_roi}" "${2:-nbv_ungated}" surface_gate=false evidence_deg=0 \
    serve_points=0
}

if [[ $STEP == all || $STEP == train ]]; then
  # One training at a time: two 2-thread trainings on 2 cores run 10x slower, not 2x.
  viewplan train --overwrite --config sac_coverage_v2.yaml --run-dir runs/sac_coverage_v2
  viewplan train --overwrite --config sac_roi.yaml --run-dir runs/sac_roi
  viewplan train --overwrite --config sac_coverage_v2_plain.yaml --run-dir runs/sac_coverage_v2_plain
  viewplan train --overwrite --config sac_coverage_v1.yaml --run-dir runs/sac_coverage_v1 --timesteps 4000
  ship sac_coverage_v2 sac_coverage_v2 best critic  # best on validation: 11,000 steps
  ship sac_roi sac_roi final critic
  ship sac_coverage_v2_plain sac_coverage_v2_plain final sample
  ship sac_coverage_v1 sac_coverage_v1 final sample
fi

if [[ $STEP == all || $STEP == nbv ]]; then
  # View-gain policy: DAgger on the cache oracle (about 10 min plus the label caches, which
  # are built once into the cache folder: about 20 min the first time).
  # Two networks: coverage with the surface input, RoIs without (README: Surface input).
  for net in nbv_coverage nbv_roi; do
    viewplan train-nbv --overwrite --config $net.yaml --run-dir runs/$net
    mkdir -p "$CK/$net"
    cp runs/$net/{policy.pt,policy.yaml,config.yaml,validation.csv,training.json} "$CK/$net/"
  done
  # the choice on validation objects: coverage (160 parts, 20 motors) and RoIs at the paper's
  # size, both networks, the 2,048-point state the tracker sends (RoIs also at evaluate's 512)
  SI="$REP/surface_input"; mkdir -p "$SI"
  cp runs/nbv_coverage/validation.csv "$SI/nbv_coverage_validation.csv"
  viewplan train-nbv --overwrite --config "$SI/nbv_coverage_seed1.yaml" \
    --run-dir runs/nbv_coverage_seed1  # the same recipe, another seed
  cp runs/nbv_coverage_seed1/validation.csv "$SI/nbv_coverage_seed1_validation.csv"
  # as chosen then: before the evidence of the views taken and the RoI network on the whole
  # state (the shipped serving, below; RoI plans use both since 2026-12-21)
  for net in nbv_coverage nbv_roi; do
    served runs/$net ${net}_chosen evidence_deg=0 serve_points=0
  done
  ungated runs/nbv_coverage_chosen nbv_coverage_ungated  # the same network without the gate
  for net in nbv_coverage_chosen nbv_coverage_seed1 nbv_coverage_ungated; do
    ck=runs/$net/policy.pt
    viewplan evaluate --task coverage --policy nbv --checkpoint $ck --split val --motors 0 \
      --parts 160 --episodes 160 --state-points 2048 --out "$SI/val_parts160_${net%_chosen}.json"
  done
  ST="$SI/tried"; mkdir -p "$ST"  # tried with the surface input, not shipped
  viewplan train-nbv --overwrite --config "$ST/parts48.yaml" --run-dir runs/nbv_surface_parts48
  rm -rf runs/nbv_surface_rounds6; cp -r runs/nbv_coverage runs/nbv_surface_rounds6
  viewplan train-nbv --config "$ST/rounds6.yaml" --run-dir runs/nbv_surface_rounds6 --resume \
    --threads 1  # two more DAgger rounds after the shipped run's four
  for t in parts48 rounds6; do
    cp runs/nbv_surface_$t/validation.csv "$ST/${t}_validation.csv"
    viewplan evaluate --task coverage --policy nbv --checkpoint runs/nbv_surface_$t/policy.pt \
      --split val --motors 0 --parts 160 --episodes 160 --state-points 2048 \
      --out "$ST/val_parts160_$t.json"
  done
  for net in nbv_coverage nbv_roi; do
    ck=runs/${net}_chosen/policy.pt  # as chosen then, without the evidence
    viewplan evaluate --task coverage --policy nbv --checkpoint $ck --split val --motors 20 \
      --episodes 20 --state-points 2048 --out "$SI/val_motors20_$net.json"
    for sp in 512 2048; do
      for n in 1 2 3; do
        RV="viewplan evaluate --task roi --n-rois $n --roi-points 150 --gt-points 2048"
        RV="$RV --policy nbv --checkpoint $ck --split val --state-points $sp"
        $RV --motors 20 --episodes 20 --out "$SI/val_roi_paper_n${n}_motors_${net}_$sp.json"
        $RV --motors 0 --parts 10 --episodes 10 \
          --out "$SI/val_roi_paper_n${n}_parts_${net}_$sp.json"
      done
    done
  done
  # Evidence of the views taken (README): the kernel width chosen on the 160 validation parts
  # (the surface input's choice above is the same network without it), the 20 validation
  # motors as a check; nbv_coverage.yaml serves the chosen 35 degrees (about 30 min)
  EV="$REP/evidence"; mkdir -p "$EV"
  for deg in 20 35 50 70; do
    served runs/nbv_coverage nbv_coverage_evidence$deg evidence_deg=$deg
    viewplan evaluate --task coverage --policy nbv --split val --motors 0 --parts 160 \
      --episodes 160 --state-points 2048 --checkpoint runs/nbv_coverage_evidence$deg/policy.pt \
      --out "$EV/val_parts160_$deg.json"
  done
  viewplan evaluate --task coverage --policy nbv --split val --motors 20 --episodes 20 \
    --state-points 2048 --checkpoint runs/nbv_coverage_evidence35/policy.pt \
    --out "$EV/val_motors20_35.json"
  # the same for the RoI network (README: Evidence of the views taken, RoIs): the width on
  # the validation RoIs at the paper's size (40 motors, 30 parts, n = 1 / 2 / 3), a check at
  # 150 of 1,024; nbv_roi.yaml serves the chosen 60 degrees (about 70 min, or two at a time)
  EVR="$EV/roi"; mkdir -p "$EVR"
  for deg in 0 20 35 60; do
    served runs/nbv_roi nbv_roi_evidence$deg evidence_deg=$deg serve_points=0
    val_rois runs/nbv_roi_evidence$deg/policy.pt "$EVR" $deg \
      $([[ $deg == 0 || $deg == 60 ]] && echo 150)
  done
  # the RoI network on up to 2,048 state points, the tracker's whole state, against the
  # trained 512 (the evidence at 60 degrees above), the same validation RoIs; nbv_roi.yaml
  # serves it (README: The network on the whole state, RoIs; about 60 min)
  mkdir -p "$REP/serve_points/tried"
  val_rois runs/nbv_roi/policy.pt "$REP/serve_points" 2048 150
  for sp in 1024 2048; do  # tried: the coverage network on more of the state (not kept)
    served runs/nbv_coverage nbv_coverage_serve$sp serve_points=$sp
    viewplan evaluate --task coverage --policy nbv --split val --motors 0 --parts 160 \
      --episodes 160 --state-points 2048 --checkpoint runs/nbv_coverage_serve$sp/policy.pt \
      --out "$REP/serve_points/tried/val_parts160_sp$sp.json"
  done
fi

if [[ $STEP == all || $STEP == demo ]]; then
  # The default coverage rl: SAC from cache-oracle demonstrations (needs the nbv step's label
  # caches), its ablation without them; the checkpoint chosen by critic serving, as served.
  viewplan train --overwrite --config sac_coverage_demo.yaml --run-dir runs/sac_coverage_demo --threads 1
  viewplan train --overwrite --config sac_coverage_demo_off.yaml --run-dir runs/sac_coverage_demo_off --threads 1
  # the DAgger arm of the ablation (README: not shipped)
  viewplan train --overwrite --config sac_coverage_dagger.yaml --run-dir runs/sac_coverage_dagger --threads 1
  viewplan validate --run-dir runs/sac_coverage_dagger --action-mode critic --episodes 24
  viewplan validate --run-dir runs/sac_coverage_demo --action-mode critic --episodes 24
  mkdir -p "$CK/sac_coverage_demo"
  cp runs/sac_coverage_demo/best_critic/{policy.pt,policy.yaml} "$CK/sac_coverage_demo/"
  echo "critic_draws: 64  # chosen on validation (README, Critic draws)" \
    >> "$CK/sac_coverage_demo/policy.yaml"
  # critic draws on the stall rule's validation sets (README: Critic draws; 10 min)
  CD="$REP/critic_draws/validation"; mkdir -p "$CD"
  for d in 16 32 64 128 256; do
    viewplan evaluate $OLD --task coverage --policy rl --critic-draws $d --split val --motors 20 \
      --episodes 20 --out "$CD/coverage_motors_$d.json"
    viewplan evaluate $OLD --task coverage --policy rl --critic-draws $d --split val --motors 0 \
      --parts 60 --episodes 60 --out "$CD/coverage_parts_$d.json"
  done
  # the same choice on three policy seeds, each inspection drawing from the seed (5 min)
  CS="$REP/critic_draws/validation_seeds"; mkdir -p "$CS"
  for d in 16 32 64 128; do
    for s in 0 1 2; do
      viewplan evaluate $OLD --task coverage --policy rl --critic-draws $d --policy-seed $s \
        --split val --motors 20 --episodes 20 --out "$CS/m_${d}_$s.json"
      viewplan evaluate $OLD --task coverage --policy rl --critic-draws $d --policy-seed $s \
        --split val --motors 0 --parts 60 --episodes 60 --out "$CS/p_${d}_$s.json"
    done
  done
  CR="$REP/critic_draws/validation_seeds_roi"; mkdir -p "$CR"  # sac_roi, the same (3 min)
  for d in 16 64; do
    for s in 0 1 2; do
      for n in 1 3; do
        RV="viewplan evaluate $OLD --task roi --n-rois $n --roi-points 150 --gt-points 2048 \
          --policy rl --critic-draws $d --policy-seed $s --split val"
        $RV --motors 20 --episodes 20 --out "$CR/n${n}_${d}_motors_$s.json"
        $RV --motors 0 --parts 20 --episodes 20 --out "$CR/n${n}_${d}_parts_$s.json"
      done
    done
  done
  V2CK="--checkpoint $CK/sac_coverage_v2/policy.pt"
  for d in 16 32 64 128; do
    viewplan evaluate $OLD --task coverage --policy rl $V2CK --critic-draws $d --split val \
      --motors 20 --episodes 20 --out "$CD/v2_coverage_motors_$d.json"
  done
  for d in 16 64; do
    viewplan evaluate $OLD --task coverage --policy rl $V2CK --critic-draws $d --split val \
      --motors 0 --parts 60 --episodes 60 --out "$CD/v2_coverage_parts_$d.json"
    for n in 1 3; do
      RV="viewplan evaluate $OLD --task roi --n-rois $n --roi-points 150 --gt-points 2048"
      RV="$RV --policy rl"
      $RV --critic-draws $d --split val --motors 20 --episodes 20 --out "$CD/roi_n${n}_${d}_motors.json"
      $RV --critic-draws $d --split val --motors 0 --parts 20 --episodes 20 \
        --out "$CD/roi_n${n}_${d}_parts.json"
    done
  done
  # DAgger with branches on the learner's states (README: not shipped; about 1 h)
  viewplan train --overwrite --config sac_coverage_dagger_branches.yaml \
    --run-dir runs/sac_coverage_dagger_branches --threads 1
  viewplan validate --run-dir runs/sac_coverage_dagger_branches --action-mode critic --episodes 24
  RB="$REP/rl_dagger_branches"; mkdir -p "$RB"
  cp runs/sac_coverage_dagger_branches/{config.yaml,demonstrations.json,training.json} "$RB/"
  cp runs/sac_coverage_dagger_branches/{eval.csv,validation_critic.csv} "$RB/"
  BR="viewplan evaluate $OLD --task coverage --policy rl --action-mode critic \
    --checkpoint runs/sac_coverage_dagger_branches/best_critic/policy.pt"
  for d in 16 64; do
    $BR --critic-draws $d --split val --motors 20 --episodes 20 --out "$RB/val_motors_$d.json"
    $BR --critic-draws $d --split val --motors 0 --parts 60 --episodes 60 \
      --out "$RB/val_parts_$d.json"
  done
  $BR --critic-draws 64 --motors 20 --episodes 20 --out "$RB/test_motors.json"
  $BR --critic-draws 64 --motors 0 --parts 10 --episodes 10 --out "$RB/test_parts.json"
  $BR --critic-draws 64 --motors 0 $MESHES --episodes 8 --out "$RB/test_meshes.json"
  cp runs/sac_coverage_demo/{config.yaml,training.json,validation_critic.csv} "$CK/sac_coverage_demo/"
  cp runs/sac_coverage_demo/eval.csv "$CK/sac_coverage_demo/validation.csv"
  # RoIs from the same oracle (greedy on the unseen RoI points; README: not shipped); its
  # caches at the RoI task's 1024 ground-truth points are built by the run the first time
  # (40 objects, about 35 min), then 45 min of training on a slow machine
  viewplan train --overwrite --config sac_roi_demo.yaml --run-dir runs/sac_roi_demo --threads 1
  viewplan validate --run-dir runs/sac_roi_demo --action-mode critic --episodes 24
  RD="$REP/rl_roi_demo"; mkdir -p "$RD"
  cp runs/sac_roi_demo/{config.yaml,demonstrations.json,training.json,validation_critic.csv} "$RD/"
  cp runs/sac_roi_demo/eval.csv "$RD/validation.csv"
  RDE="viewplan evaluate $OLD --task roi --roi-points 150 --policy rl --action-mode critic \
    --checkpoint runs/sac_roi_demo/best_critic/policy.pt --policy heuristic"
  for n in 1 2 3; do  # the limits' episodes, the validation pick
    $RDE --gt-points 2048 --n-rois $n --motors 20 --episodes 20 --out "$RD/test_paper_n${n}_motors.json"
    $RDE --gt-points 2048 --n-rois $n --motors 0 --parts 10 --episodes 10 \
      --out "$RD/test_paper_n${n}_parts.json"
    $RDE --gt-points 2048 --n-rois $n --motors 0 $MESHES --episodes 8 \
      --out "$RD/test_paper_n${n}_meshes.json"
    $RDE --n-rois $n --motors 20 --episodes 20 --out "$RD/test_150_n${n}_motors.json"
  done
  # other training seeds, the same command again, twice the training parts (README: Other
  # training seeds, more training parts; not shipped; about 20 min a run, 5 min a check)
  val3() {  # val3 CHECKPOINT PREFIX: critic serving at 64 draws on policy seeds 0 1 2
    # (final/ of a run validated in mean mode says no action_mode)
    local CV="viewplan evaluate $OLD --task coverage --policy rl --checkpoint $1"
    CV="$CV --action-mode critic"
    for s in 0 1 2; do
      $CV --critic-draws 64 --policy-seed $s --split val --motors 20 --episodes 20 \
        --out "${2}_motors_policyseed$s.json"
      $CV --critic-draws 64 --policy-seed $s --split val --motors 0 --parts 60 --episodes 60 \
        --out "${2}_parts_policyseed$s.json"
    done
  }
  rl_run() {  # rl_run RUN PREFIX TRAIN_ARGS...: train, re-score its checkpoints as served
    local run=$1 pre=$2; shift 2
    viewplan train --overwrite --run-dir "$run" --threads 1 "$@"
    viewplan validate --run-dir "$run" --action-mode critic --episodes 24
    for f in training.json validation_critic.csv; do cp "$run/$f" "${pre}_$f"; done
  }
  RS="$REP/rl_training_seeds"; mkdir -p "$RS"
  for t in 0 1 2; do
    RUN=runs/sac_coverage_demo_seed$t; PRE="$RS/seed$t"
    if [[ $t == 0 ]]; then PRE="$RS/seed0_rerun"; fi
    rl_run $RUN "$PRE" --config sac_coverage_demo.yaml --seed $t
    val3 $RUN/final/policy.pt "${PRE}_final_val"
    if [[ $t != 0 ]]; then val3 $RUN/best_critic/policy.pt "${PRE}_pick_val"; fi
  done
  # three times the online steps, the same config otherwise (26 min online, 10 min validate)
  RUN=runs/sac_coverage_demo_15k; PRE="$RS/steps15k"
  rl_run $RUN "$PRE" --config sac_coverage_demo.yaml --timesteps 15000
  cp $RUN/eval.csv "${PRE}_eval.csv"
  val3 $RUN/final/policy.pt "${PRE}_final_val"
  val3 $RUN/best_critic/policy.pt "${PRE}_pick_val"
  MP="$REP/more_parts"; mkdir -p "$MP"
  RUN=runs/sac_coverage_demo_parts48
  rl_run $RUN "$MP/rl" --config sac_coverage_demo_parts48.yaml
  cp $RUN/config.yaml "$MP/rl_config.yaml"
  val3 $RUN/final/policy.pt "$MP/rl_val"
  viewplan train-nbv --overwrite --config nbv_coverage_parts48.yaml --threads 1
  for f in config.yaml training.json validation.csv; do
    cp runs/nbv_coverage_parts48/$f "$MP/nbv_$f"
  done
  ungated
  for ck in runs/nbv_coverage_parts48 runs/nbv_ungated; do
    NV="viewplan evaluate $OLD --task coverage --policy nbv --checkpoint $ck/policy.pt --split val"
    tag=nbv_shipped  # the shipped network as it was served then (no surface gate)
    if [[ $ck == runs/nbv_coverage_parts48 ]]; then tag=nbv; fi
    $NV --motors 20 --episodes 20 --out "$MP/${tag}_val_motors.json"
    $NV --motors 0 --parts 60 --episodes 60 --out "$MP/${tag}_val_parts.json"
  done
  viewplan evaluate $OLD --task coverage --policy greedy --split val --motors 0 --parts 60 \
    --episodes 60 --out "$MP/greedy_val_parts.json"
  mkdir -p "$REP/val_parts160"
  viewplan evaluate $OLD --task coverage --policy nbv --split val --motors 0 --parts 160 \
    --episodes 160 --checkpoint runs/nbv_coverage_parts48/policy.pt \
    --out "$REP/val_parts160/nbv_parts48.json"
  OC="$REP/occluders"; mkdir -p "$OC" runs/nbv_shipped_occluders  # README: Denser occluders
  viewplan train-nbv --overwrite --config nbv_coverage_occluders.yaml --threads 1
  cp runs/nbv_coverage_occluders/validation.csv "$OC/nbv_validation.csv"
  cp runs/nbv_ungated/policy.pt runs/nbv_shipped_occluders/  # the shipped net, dense z-buffer
  sed 's/^  depth_tolerance: .*/&\n  occluder_points: 2048/' runs/nbv_ungated/policy.yaml \
    > runs/nbv_shipped_occluders/policy.yaml
  for ck in runs/nbv_ungated runs/nbv_shipped_occluders runs/nbv_coverage_occluders; do
    name=$(basename $ck); if [[ $name == nbv_ungated ]]; then name=nbv_coverage; fi
    viewplan evaluate --task coverage --policy nbv --checkpoint $ck/policy.pt --split val \
      --motors 0 --parts 160 --episodes 160 --state-points 2048 \
      --out "$OC/val_parts160_$name.json"
  done
fi

if [[ $STEP == all || $STEP == sl ]]; then
  viewplan dataset --motors 30 --samples 4000 --out datasets/sl_train
  viewplan dataset --split test --motors 10 --samples 500 --seed 1 --out datasets/sl_test
  viewplan sl-report --overwrite --data datasets/sl_train --test-data datasets/sl_test --out runs/sl_report --epochs 12
  mkdir -p "$REP" "$CK/sl_pointnet" "$CK/sl_pcn"
  cp runs/sl_report/report.md runs/sl_report/report.json "$REP/"
  mv "$REP/report.md" "$REP/sl_table.md"; mv "$REP/report.json" "$REP/sl_table.json"
  cp runs/sl_report/pointnet_run0/{model.pt,model.yaml,log.csv,metrics.json} "$CK/sl_pointnet/"
  cp runs/sl_report/pcn_run0/{model.pt,model.yaml,log.csv,metrics.json} "$CK/sl_pcn/"
  # The wider object set (30 motors + 30 parts, 8,000 samples): reported, not shipped
  viewplan dataset --motors 30 --parts 30 --samples 8000 --out datasets/sl_train_wide
  viewplan sl-report --overwrite --data datasets/sl_train_wide --test-data datasets/sl_test \
    --out runs/sl_report_wide --epochs 12 --encoders pointnet pcn
  cp runs/sl_report_wide/report.md "$REP/sl_table_wide.md"
  cp runs/sl_report_wide/report.json "$REP/sl_table_wide.json"
fi

mkdir -p "$REP"
EV="viewplan evaluate $OLD --motors 20 --episodes 20"
if [[ $STEP == all || $STEP == evaluate || $STEP == coverage ]]; then
  V2="--checkpoint $CK/sac_coverage_v2/policy.pt"  # the paper's setting (the default rl
  # is sac_coverage_demo: limits step)
  $EV --task coverage --policy rl $V2 --policy greedy --policy heuristic --policy random \
    --out "$REP/coverage_v2.json"
  for mode in mean sample; do
    $EV --task coverage --policy rl $V2 --action-mode $mode --out "$REP/coverage_v2_$mode.json"
  done
  $EV --task coverage --policy rl --checkpoint "$CK/sac_coverage_v2_plain/policy.pt" \
    --out "$REP/coverage_v2_plain.json"
  $EV --task coverage --state v1 --policy rl --checkpoint "$CK/sac_coverage_v1/policy.pt" \
    --out "$REP/coverage_v1.json"
  viewplan evaluate $OLD --task coverage --policy rl $V2 --policy greedy --policy heuristic \
    --policy random --motors 0 $MESHES --episodes 8 --out "$REP/coverage_real_meshes.json"
  RS="$REP/rl_stall"; mkdir -p "$RS"  # sac_coverage_v2 on the limits' episodes (2 min)
  $EV --task coverage --policy rl $V2 --out "$RS/coverage_v2_motors.json"
  viewplan evaluate $OLD --task coverage --policy rl $V2 --motors 0 --parts 10 --episodes 10 \
    --out "$RS/coverage_v2_parts.json"
  viewplan evaluate $OLD --task coverage --policy rl $V2 --motors 0 $MESHES --episodes 8 \
    --out "$RS/coverage_v2_meshes.json"
  viewplan plot --evals "$REP/coverage_v2.json" "$REP/coverage_v2_plain.json" \
    "$REP/coverage_v1.json" --out "$REP/coverage.png"
  viewplan plot --evals "$REP/coverage_real_meshes.json" --out "$REP/coverage_real_meshes.png"
  # the default rl on the tracker node's 2,048-point state, as the graph serves it (README:
  # RoIs on the served state, its last sentences; 2 min)
  SV="$REP/served_state"; mkdir -p "$SV"
  per_family "$SV/rl_coverage" viewplan evaluate --policy rl
fi

if [[ $STEP == all || $STEP == evaluate || $STEP == roi ]]; then
  for n in 1 2 3; do
    $EV --task roi --n-rois $n --roi-points 150 --policy rl --policy sl --policy greedy \
      --policy heuristic --out "$REP/roi_n${n}_150.json"
    $EV --task roi --n-rois $n --roi-points 150 --policy nbv --out "$REP/roi_n${n}_150_nbv.json"
  done
  for m in 50 250; do
    $EV --task roi --n-rois 1 --roi-points $m --policy rl --policy sl --policy greedy \
      --out "$REP/roi_n1_${m}.json"
  done
  for n in 1 2 3; do  # the paper's RoI size: 150 of 2048 ground-truth points (7.3 %)
    $EV --task roi --n-rois $n --roi-points 150 --gt-points 2048 --policy rl --policy sl \
      --policy greedy --policy heuristic --out "$REP/roi_n${n}_paper.json"
    $EV --task roi --n-rois $n --roi-points 150 --gt-points 2048 --policy nbv \
      --out "$REP/roi_n${n}_paper_nbv.json"
  done
  viewplan plot --evals "$REP/roi_n1_150.json" --out "$REP/roi_n1.png"
  viewplan plot --evals "$REP/roi_n3_150.json" --out "$REP/roi_n3.png"
  # sl as served (search around the regression) per family, on the limits' episodes, and
  # what each sl_mode gives on the test motors (4 min)
  SLS="$REP/sl_search"; mkdir -p "$SLS"
  SL="viewplan evaluate $OLD --task roi --roi-points 150 --policy sl"
  for size in paper 150; do
    GT=$([[ $size == paper ]] && echo "--gt-points 2048" || true)
    for n in 1 2 3; do
      per_family "$SLS/${size}_n${n}" $SL $GT --n-rois $n
    done
    for mode in regress aim; do
      $SL $GT --n-rois 1 --motors 20 --episodes 20 --sl-mode $mode \
        --out "$SLS/${size}_n1_motors_$mode.json"
    done
  done
  for m in 50 250; do
    viewplan evaluate $OLD --task roi --n-rois 1 --roi-points $m --policy sl --motors 20 \
      --episodes 20 --out "$SLS/roi${m}_n1_motors.json"
  done
  # nbv as served (the refined RoI view) on the limits' parts and meshes episodes (8 min)
  NB="$REP/nbv_roi"; mkdir -p "$NB"
  for size in paper 150; do
    GT=$([[ $size == paper ]] && echo "--gt-points 2048" || true)
    for n in 1 2 3; do
      NBV="viewplan evaluate $OLD --task roi --roi-points 150 --policy nbv $GT --n-rois $n"
      NBV="$NBV --motors 0"
      $NBV --parts 10 --episodes 10 --out "$NB/${size}_n${n}_parts.json"
      $NBV $MESHES --episodes 8 --out "$NB/${size}_n${n}_meshes.json"
    done
  done
  # rl as served (with its stall rule) per family, on the same episodes (README: the rl
  # stall rule; 4 min)
  RS="$REP/rl_stall"; mkdir -p "$RS"
  for n in 1 2 3; do
    R="viewplan evaluate $OLD --task roi --roi-points 150 --policy rl --n-rois $n"
    $R --gt-points 2048 --motors 20 --episodes 20 --out "$RS/paper_n${n}_motors.json"
    $R --gt-points 2048 --motors 0 --parts 10 --episodes 10 --out "$RS/paper_n${n}_parts.json"
    $R --gt-points 2048 --motors 0 $MESHES --episodes 8 --out "$RS/paper_n${n}_meshes.json"
    $R --motors 20 --episodes 20 --out "$RS/150_n${n}_motors.json"
  done
  for n in 1 2 3; do  # coverage-per-view curves of sl and nbv as served, per family
    for fam in motors parts meshes; do
      NBF="$NB/paper_n${n}_${fam}.json"
      [[ $fam == motors ]] && NBF="$REP/roi_n${n}_paper_nbv.json"
      viewplan plot --evals "$SLS/paper_n${n}_${fam}.json" "$NBF" \
        --out "$SLS/paper_n${n}_${fam}_sl_nbv.png"
    done
  done
  # sl and nbv on the tracker node's 2,048-point state, as the graph serves them (README: RoIs
  # on the served state; about 26 min)
  SV="$REP/served_state"; mkdir -p "$SV"
  for policy in sl nbv; do
    for size in paper 150; do
      GT=$([[ $size == paper ]] && echo "--gt-points 2048" || true)
      for n in 1 2 3; do
        per_family "$SV/${policy}_${size}_n${n}" viewplan evaluate --task roi --roi-points 150 \
          --policy $policy $GT --n-rois $n
      done
    done
  done
fi

if [[ $STEP == all || $STEP == evaluate || $STEP == limits ]]; then
  viewplan limits $OLD --motors 20 --parts 10 $MESHES --out "$REP/limits.json"
  RSD="$REP/rl_seeds"; mkdir -p "$RSD"  # the default rl's figures on other policy seeds
  for s in 0 1 2; do
    viewplan evaluate $OLD --policy rl --policy-seed $s --motors 20 --episodes 20 \
      --out "$RSD/test_motors_$s.json"
    viewplan evaluate $OLD --policy rl --policy-seed $s --motors 0 --parts 10 --episodes 10 \
      --out "$RSD/test_parts_$s.json"
    viewplan evaluate $OLD --policy rl --policy-seed $s --motors 0 $MESHES --episodes 8 \
      --out "$RSD/test_meshes_$s.json"
  done
  # nbv as served: on the tracker node's 2,048-point state, which its surface gate needs
  SP="--state-points 2048"
  viewplan limits --motors 20 --parts 10 $MESHES --policy nbv $SP --out "$REP/limits_nbv.json"
  mkdir -p "$REP/test_parts40"  # the 10 test parts and the next 30 (README: more test parts)
  viewplan limits --motors 0 --parts 40 --policy greedy --policy nbv --policy rl \
    --policy heuristic $SP --out "$REP/test_parts40/limits_parts40.json"
  mkdir -p "$REP/val_parts160"  # all 160 validation parts (README: more test parts)
  viewplan evaluate --task coverage --policy nbv --policy greedy --split val --motors 0 \
    --parts 160 --episodes 160 $SP --out "$REP/val_parts160/nbv_greedy.json"
  mkdir -p "$REP/test_parts100"  # the first 100 test parts (README: 100 test parts)
  for p in nbv greedy; do
    viewplan evaluate --task coverage --policy $p --split test --motors 0 --parts 100 \
      --episodes 100 $SP --out "$REP/test_parts100/$p.json"
  done
  SG="$REP/surface_gate"; mkdir -p "$SG"  # README: Surface gate; the same episodes ungated
  ungated
  E="viewplan evaluate --task coverage --policy nbv --split test $SP"
  E="$E --checkpoint runs/nbv_ungated/policy.pt"
  $E --motors 0 --parts 100 --episodes 100 --out "$SG/test_parts100_ungated_2048.json"
  $E --motors 20 --episodes 20 --out "$SG/test_motors_ungated_2048.json"
  $E --motors 0 --parts 10 --episodes 10 --out "$SG/test_parts10_ungated_2048.json"
  $E --motors 0 $MESHES --episodes 8 --out "$SG/meshes_ungated_2048.json"
  for n in 1 2 3; do  # RoIs at the paper's size against each object's optimum, per family
    viewplan limits $OLD --task roi --n-rois $n --roi-points 150 --gt-points 2048 --motors 20 \
      --parts 10 $MESHES --policy greedy --policy heuristic --policy random --policy rl \
      --policy sl --policy nbv --out "$REP/limits_roi_paper_n${n}.json"
  done
  viewplan limits $OLD --task roi --n-rois 1 --roi-points 150 --motors 20 --parts 10 $MESHES \
    --policy greedy --policy rl --policy sl --policy nbv --out "$REP/limits_roi_150_n1.json"
fi

if [[ $STEP == all || $STEP == evaluate || $STEP == cell ]]; then
  # under the shipped robot cell against free space, the same episodes (README: Cell against
  # free space): coverage on 10 test motors, RoIs (one and three) on 4; about 10 min
  CELL="--cell viewplan_ros/config/cells/ur5_turntable.yaml --parts 0"
  viewplan limits $CELL --motors 10 --min-episodes 10 --policy greedy --policy heuristic \
    --policy random --policy rl --policy nbv --out "$REP/cell_coverage.json"
  for n in 1 3; do
    out="$REP/cell_roi.json"; [[ $n == 3 ]] && out="$REP/cell_roi_n3.json"
    viewplan limits $CELL --task roi --n-rois $n --motors 4 --min-episodes 4 --policy sl \
      --policy greedy --policy heuristic --policy rl --policy nbv --out "$out"
  done
fi
