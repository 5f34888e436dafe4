#!/usr/bin/env bash
# scripts/reference-run's refusals and bookkeeping, training nothing but one
# iteration (for a real checkpoint): a second run on a held lock, a bad
# --until, a stage whose input is missing or corrupt, --status, --save-wip
# (checkpoints slimmed) and a corrupt restore, and the ship stage (its manifest, and the comparison with a shipped student, --ship-anyway). Usage: reference_run_test.sh (from any directory; needs
# build/bin/heft and build/bin/labeler).
set -uo pipefail
ROOT=$(cd "$(dirname "$0")/../.." && pwd)
RUN="$ROOT/scripts/reference-run"
T=$(mktemp -d)
trap 'kill $holder 2>/dev/null; rm -rf "$T"' EXIT
failures=0
# Never the repository's models/g1/policies/wip.
export HEFT_REFERENCE_WIP="$T/nowip"
check() {  # check NAME EXPECTED_RC PATTERN RC OUTPUT
  if [ "$4" != "$2" ] || ! grep -q -- "$3" <<<"$5"; then
    echo "FAIL $1: exit $4 (expected $2), output:"; echo "$5" | sed 's/^/    /'; echo "    (expected to contain: $3)"
    failures=$((failures + 1))
  else
    echo "ok   $1"
  fi
}

# 1. The lock: a holder keeps it (and its pid in the file); a run refuses.
mkdir -p "$T/locked"
( exec 9>>"$T/locked/reference-run.lock"; flock 9; echo $BASHPID >"$T/locked/reference-run.lock"; exec sleep 120 ) &
holder=$!
for _ in $(seq 100); do [ -s "$T/locked/reference-run.lock" ] && break; sleep 0.05; done
out=$("$RUN" --dir "$T/locked" 2>&1); rc=$?
check "second run refuses, naming the lock and the holder's pid" 1 "reference-run.lock is held by pid $holder" $rc "$out"
kill $holder 2>/dev/null; wait $holder 2>/dev/null

# 2. A bad --until names the stages.
out=$("$RUN" --dir "$T/bad" --until nope 2>&1); rc=$?
check "--until names the stages" 2 "expected one of data expert caps" $rc "$out"

# 3. A stage whose input is missing: expert without the data stage's library.
mkdir -p "$T/missing/stages"
echo "wall 0 s, cpu 0 s (test)" >"$T/missing/stages/data.done"
out=$("$RUN" --dir "$T/missing" --until expert 2>&1); rc=$?
check "a missing input names the stage and the library" 1 "stage expert: input $T/missing/data/split/train is missing" $rc "$out"

# 4. A corrupt input: an index that is not a library; heft names the file,
# the script names the stage.
mkdir -p "$T/corrupt/stages" "$T/corrupt/data/split/train"
echo "wall 0 s, cpu 0 s (test)" >"$T/corrupt/stages/data.done"
echo "not a protobuf" >"$T/corrupt/data/split/train/index.pb"
out=$("$RUN" --dir "$T/corrupt" --until expert 2>&1); rc=$?
if [ $rc -ne 0 ] && grep -q "index.pb" <<<"$out" && grep -q "stage expert: heft train exited with status" <<<"$out"; then
  echo "ok   a corrupt input fails naming the file and the stage"
else
  echo "FAIL a corrupt input: exit $rc, output:"; echo "$out" | sed 's/^/    /'; failures=$((failures + 1))
fi
[ -f "$T/corrupt/stages/expert.done" ] && { echo "FAIL the failed stage was marked done"; failures=$((failures + 1)); }

# 5. --status lists every stage.
out=$("$RUN" --dir "$T/missing" --status 2>&1); rc=$?
check "--status" 0 "data: done (wall 0 s" $rc "$out"
grep -q "eval: not done" <<<"$out" || { echo "FAIL --status lacks eval"; failures=$((failures + 1)); }

# A real training checkpoint (one iteration on two generated clips), with
# the optimizer state that --save-wip and ship leave out.
HEFT="$ROOT/build/bin/heft"
"$HEFT" motion generate --robot g1 --out "$T/ckpt/lib" --count 2 --seed 3 >/dev/null 2>&1 &&
  "$HEFT" train --config "$ROOT/configs/train/g1_teacher.textproto" --set "run_dir=\"$T/ckpt/run\"" \
    --set "motions=\"$T/ckpt/lib\"" --set max_iterations=1 --set max_minutes=0 --set checkpoint_every=1 \
    >"$T/ckpt/train.log" 2>&1 || { echo "FAIL making a checkpoint:"; cat "$T/ckpt/train.log"; exit 1; }
CKPT="$T/ckpt/run/checkpoints/teacher_00000001.ckpt"
"$HEFT" checkpoint slim "$CKPT" --out "$T/ckpt/slim.ckpt" >/dev/null
full_size=$(stat -c %s "$CKPT") slim_size=$(stat -c %s "$T/ckpt/slim.ckpt")
[ "$slim_size" -lt "$((full_size * 2 / 3))" ] ||
  { echo "FAIL checkpoint slim: $slim_size bytes of $full_size (Adam's moments are 2x the parameters)"; failures=$((failures + 1)); }
out=$("$HEFT" checkpoint slim "$T/ckpt/lib/index.pb" --out "$T/ckpt/x.ckpt" 2>&1); rc=$?
check "checkpoint slim of a non-checkpoint names it" 2 "$T/ckpt/lib/index.pb" $rc "$out"

# 6. --save-wip and the restore: a fresh DIR restores the saved files; a
# saved file that no longer matches the manifest is refused, naming it.
export HEFT_REFERENCE_WIP="$T/wip"
mkdir -p "$T/saved/stages" "$T/saved/expert" "$T/saved/policy/checkpoints"
echo "wall 1 s, cpu 1 s (test)" >"$T/saved/stages/expert.done"
cp "$CKPT" "$T/saved/expert/expert.ckpt"
cp "$CKPT" "$T/saved/policy/checkpoints/teacher_00000250.ckpt"
out=$("$RUN" --dir "$T/saved" --save-wip 2>&1); rc=$?
check "--save-wip" 0 "saved 3 files to $T/wip" $rc "$out"
# Training checkpoints are slimmed; the expert is copied as it is (its caps
# file names it by CRC).
grep -q "^policy/checkpoints/teacher_00000250.ckpt $slim_size " "$T/wip/manifest.txt" ||
  { echo "FAIL manifest lacks the teacher checkpoint, slimmed to $slim_size bytes:"; cat "$T/wip/manifest.txt"; failures=$((failures + 1)); }
grep -q "^expert/expert.ckpt $full_size " "$T/wip/manifest.txt" ||
  { echo "FAIL manifest lacks expert/expert.ckpt as it is ($full_size bytes):"; cat "$T/wip/manifest.txt"; failures=$((failures + 1)); }
out=$("$RUN" --dir "$T/empty" --save-wip 2>&1); rc=$?
check "--save-wip without a finished stage refuses" 1 "has no finished stage: nothing to save" $rc "$out"
[ -f "$T/wip/manifest.txt" ] || { echo "FAIL the refused save removed the saved copy"; failures=$((failures + 1)); }
echo "teacher bytez" >"$T/wip/policy/checkpoints/teacher_00000250.ckpt"
out=$("$RUN" --dir "$T/fresh" --until data 2>&1); rc=$?
check "a corrupt saved file is refused, naming it" 1 "$T/wip/policy/checkpoints/teacher_00000250.ckpt: size 14, CRC" $rc "$out"
[ -f "$T/fresh/stages/data.done" ] && { echo "FAIL the data stage ran after a failed restore"; failures=$((failures + 1)); }

# 7. The ship stage: the files, their sizes and CRC-64s as heft computes
# them, each stage's seconds and frames, the eval tables.
S="$T/shipping"
mkdir -p "$S/stages" "$S/expert" "$S/caps"
for st in data expert caps teacher adapter student eval; do echo "wall 10 s, cpu 20 s, 1 sitting, finished x, git y" >"$S/stages/$st.done"; done
echo 1.50 >"$S/stages/teacher.mframes"
echo "student bytes" >"$S/student.policy"; cp "$T/ckpt/slim.ckpt" "$S/expert/expert.ckpt"; echo "caps" >"$S/caps/train.caps"
for e in d_random d_dynamic d_vr; do mkdir -p "$S/eval/$e"; printf '| policy | "success" |\n|---|---|\n| student | 0.9 |\n' >"$S/eval/$e/table.md"; done
out=$(HEFT_REFERENCE_SHIP_DIR="$T/ship" "$RUN" --dir "$S" 2>&1); rc=$?
read -r crc size _ < <("$ROOT/build/bin/heft" checksum "$T/ship/student.policy")
check "ship" 0 "stage ship: $T/ship" $rc "$out"
for want in "files { path: \"student.policy\" size: $size crc64: $crc" "files { path: \"expert.ckpt\" size: $slim_size " 'stages { name: "teacher" wall_s: 10 cpu_s: 20 frames: 1500000 config: "configs/train/g1_reference_teacher.textproto" git_revision: "y" }' 'eval_tables: "## d_random\n| policy | \"success\" |'; do
  grep -qF "$want" "$T/ship/manifest.textproto" || { echo "FAIL manifest lacks: $want"; cat "$T/ship/manifest.textproto"; failures=$((failures + 1)); }
done

# 8. A student is shipped there now: the next ship first evaluates both on
# the validation clips (made here, as the run would); the shipped "student"
# is no policy, so its eval fails, the stage says so and ships nothing, and
# it is not marked done. --ship-anyway replaces it without comparing.
rm "$S/stages/ship.done"
echo "newer student bytes" >"$S/student.policy"
out=$(HEFT_REFERENCE_SHIP_DIR="$T/ship" "$RUN" --dir "$S" 2>&1); rc=$?
check "ship over a shipped student compares them first" 1 "stage ship: heft eval of $T/ship/student.policy on the validation clips failed" $rc "$out"
[ -f "$S/data/validation/recipe" ] || { echo "FAIL the gate did not make the validation clips"; failures=$((failures + 1)); }
[ -f "$S/stages/ship.done" ] && { echo "FAIL a refused ship was marked done"; failures=$((failures + 1)); }
grep -qx "student bytes" "$T/ship/student.policy" || { echo "FAIL a refused ship replaced the shipped student"; failures=$((failures + 1)); }
out=$(HEFT_REFERENCE_SHIP_DIR="$T/ship" "$RUN" --dir "$S" --ship-anyway 2>&1); rc=$?
check "--ship-anyway" 0 "--ship-anyway: $T/ship/student.policy is replaced without a comparison" $rc "$out"
grep -qx "newer student bytes" "$T/ship/student.policy" || { echo "FAIL --ship-anyway did not ship the new student"; failures=$((failures + 1)); }

[ $failures -eq 0 ] && echo "reference_run_test: all passed" || echo "reference_run_test: $failures failed"
exit $((failures > 0))
