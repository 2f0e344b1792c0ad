#!/usr/bin/env bash
# The o_t ablation of issue 7 on synthetic data: the same generator at coupling 1 and 0 (with
# --no-self-occlusion, so that o_t carries only the interaction), then for each training seed
# ours, ours-no-ot, ours-regression, ours-no-xt, ours-no-both, ours tested with zero and random
# o_t, and ours trained and tested with the interactee's ground-truth 3D pose (gt3d), each
# scored under the clean protocol and compared in a report (paired bootstrap tests).
#
#   scripts/experiments/ot_ablation.sh OUT [SEQUENCES_PER_ACTIVITY] [FRAMES] [EPOCHS] [SEEDS...]
#
# The fourth session ran `ot_ablation.sh /tmp/exp8 12 600 60 1` (about 40 minutes on 2 cores).
# PREV_NOISE=0.3 trains with that fraction of noised previous-frame inputs (default 0, the
# paper's teacher forcing; see the model's `prev_noise`). OT_INPUT=openpose_centred trains on
# the keypoints relative to the interactee's neck, OT_INPUT=openpose_lifted on the interactee's
# 3D pose estimated from them (default openpose, the paper's o_t).
# CAPTURES=kinect generates one capture only (default kinect,panoptic).
# With several seeds, `compare-c1.md` and `compare-c0.md` test ours against ours-no-ot over
# the trainings and the sequences (`you2me-bench compare`), and `compare-interaction.md` the
# coupling-1 gap minus the coupling-0 gap.
set -euo pipefail
out=${1:?usage: ot_ablation.sh OUT [SEQUENCES_PER_ACTIVITY] [FRAMES] [EPOCHS] [SEEDS...]}
per=${2:-12}; frames=${3:-600}; epochs=${4:-60}; shift $(( $# < 4 ? $# : 4 ))
seeds=("$@"); [ ${#seeds[@]} -gt 0 ] || seeds=(1)
here=$(cd "$(dirname "$0")/../.." && pwd)
bin="$here/target/release/you2me-bench"
[ -x "$bin" ] || (cd "$here" && cargo build --release --locked)
mkdir -p "$out"
cfg="$out/config.json"; cfg3d="$out/config-gt3d.json"
noise=${PREV_NOISE:-0}
ot_input=${OT_INPUT:-openpose}
captures=${CAPTURES:-kinect,panoptic}
echo "{\"preset\":\"small\",\"epochs\":$epochs,\"hidden\":128,\"embed\":64,\"prev_noise\":$noise,\"ot_input\":\"$ot_input\"}" > "$cfg"
echo "{\"preset\":\"small\",\"epochs\":$epochs,\"hidden\":128,\"embed\":64,\"prev_noise\":$noise,\"ot_input\":\"gt3d\"}" > "$cfg3d"
for c in 1 0; do
  if [ ! -f "$out/data-c$c/manifest.json" ]; then
    rm -rf "$out/release-c$c"
    # exact (rotation-only) homographies: the world the README's o_t finding was measured on
    "$bin" synth --out "$out/release-c$c" --frames "$frames" --sequences-per-activity "$per" --seed 31 \
      --coupling "$c" --no-self-occlusion --homography exact --captures "$captures" > /dev/null
    "$bin" ingest "$out/release-c$c" --out "$out/data-c$c" --no-images > /dev/null
  fi
done
# train (once) and evaluate one method: data tag, method, seed, config, model suffix, o_t source
run() {
  local data=$1 method=$2 seed=$3 config=$4 suffix=$5 source=$6
  local model="$out/models-$data-seed$seed/$method$suffix"
  [ -f "$model/model.json" ] || "$bin" train --data "$out/data-$data" --method "$method" --split alternating \
    --config "$config" --seed "$seed" --out "$model" > /dev/null
  "$bin" eval --data "$out/data-$data" --method "$method" --model "$model" --split alternating \
    --protocol clean --bootstrap 2000 --ot-source "$source" --out "$out/results-$data-seed$seed" > /dev/null
}
for seed in "${seeds[@]}"; do
  for c in c1 c0; do
    for m in ours ours-no-ot ours-regression ours-no-xt ours-no-both; do run $c $m "$seed" "$cfg" "" openpose; done
    run $c ours "$seed" "$cfg" "" zero
    run $c ours "$seed" "$cfg" "" random
    run $c ours "$seed" "$cfg3d" -gt3d gt3d
    "$bin" report --results "$out/results-$c-seed$seed" --out "$out/report-$c-seed$seed" > /dev/null
    echo "coupling ${c#c}, seed $seed: $out/report-$c-seed$seed/report.md"
  done
done
if [ ${#seeds[@]} -gt 1 ]; then
  for c in c1 c0; do
    a=(); b=()
    for seed in "${seeds[@]}"; do a+=("$out/results-$c-seed$seed/ours"); b+=("$out/results-$c-seed$seed/ours-no-ot"); done
    "$bin" compare --a "${a[@]}" --b "${b[@]}" --by-activity > "$out/compare-$c.md"
    echo "coupling ${c#c}, ours vs ours-no-ot over ${#seeds[@]} trainings: $out/compare-$c.md"
  done
  # the interaction: the coupling-1 gap minus the coupling-0 gap
  ia=(); ib=(); ca=(); cb=()
  for seed in "${seeds[@]}"; do
    ia+=("$out/results-c1-seed$seed/ours"); ib+=("$out/results-c1-seed$seed/ours-no-ot")
    ca+=("$out/results-c0-seed$seed/ours"); cb+=("$out/results-c0-seed$seed/ours-no-ot")
  done
  "$bin" compare --a "${ia[@]}" --b "${ib[@]}" --control-a "${ca[@]}" --control-b "${cb[@]}" --by-activity > "$out/compare-interaction.md"
  echo "the o_t gap at coupling 1 minus the gap at coupling 0: $out/compare-interaction.md"
fi
