#!/usr/bin/env bash
# Mutation testing of the numerical core (docs/testing.md). Not part of CI: a
# benchmark of the test suite. Needs `python -m pip install "mutmut>=3.10"`.
#   bash scripts/mutation.sh            # every group below, in this order, one mutant at a time
#   bash scripts/mutation.sh physics    # one group (memory, tasks, physics, learn, trainer, maze)
#   bash scripts/mutation.sh report     # only rewrite assets/mutation/ from mutants/
#   MUTATION_RESUME=1 bash scripts/mutation.sh trainer   # only the group's mutants with no result yet
# Settings (files, tests, process isolation) are in pyproject.toml [tool.mutmut]; the
# results accumulate in mutants/ (delete it after changing tests or code).
set -euo pipefail
cd "$(dirname "$0")/.."
export MPLBACKEND=Agg
# the functions that compute rewards, observations, dynamics, gradients and updates
declare -A GROUP
GROUP[physics]='mbptt_mjx.bodies.point_mass.x_thesis_velocity__mutmut_*
mbptt_mjx.bodies.point_mass.xǁPointMassBodyǁstep__mutmut_*
mbptt_mjx.bodies.randlov.x_accelerations__mutmut_*
mbptt_mjx.bodies.randlov.x_step__mutmut_*
mbptt_mjx.bodies.randlov.x_goal_angle__mutmut_*
mbptt_mjx.bodies.randlov.x_heading__mutmut_*
mbptt_mjx.env.x_freeze__mutmut_*
mbptt_mjx.env.x_safe_norm__mutmut_*'
GROUP[tasks]='mbptt_mjx.tasks.organism.x_food_density__mutmut_*
mbptt_mjx.tasks.organism.x_omniscient_return__mutmut_*
mbptt_mjx.tasks.organism.xǁOrganismEnvǁ_obs__mutmut_*
mbptt_mjx.tasks.organism.xǁOrganismEnvǁstep__mutmut_*
mbptt_mjx.tasks.organism.xǁOrganismEnvǁreset_uniform__mutmut_*
mbptt_mjx.tasks.organism.xǁOrganismEnvǁsample_start__mutmut_*
mbptt_mjx.tasks.bicycle.x_fbbf__mutmut_*
mbptt_mjx.tasks.bicycle.x_penalty_terms__mutmut_*
mbptt_mjx.tasks.bicycle.x_progress_reward__mutmut_*
mbptt_mjx.tasks.bicycle.xǁBicycleEnvǁstep__mutmut_*
mbptt_mjx.tasks.bicycle.xǁBicycleEnvǁactions__mutmut_*
mbptt_mjx.tasks.bicycle.xǁBicycleEnvǁobserve__mutmut_*'
GROUP[memory]='mbptt_mjx.memory.x_*_cell__mutmut_*
mbptt_mjx.memory.x__mgu_*__mutmut_*
mbptt_mjx.memory.xǁMemoryEnvǁstep__mutmut_*'
GROUP[learn]='mbptt_mjx.learn.rollout.x_*__mutmut_*
mbptt_mjx.learn.train.x_guard_update__mutmut_*
mbptt_mjx.learn.train.x_where_seeds__mutmut_*'
GROUP[trainer]='mbptt_mjx.learn.train.x_make_train__mutmut_*
mbptt_mjx.learn.train.x_make_optimizer__mutmut_*'
GROUP[maze]='mbptt_mjx.maze.learn.x_train_tabular__mutmut_*'
ORDER=(memory tasks physics learn trainer maze)
case "${1:-all}" in
  all) groups=("${ORDER[@]}") ;;
  report) groups=() ;;
  *) groups=("$1") ;;
esac
for g in "${groups[@]}"; do
  mapfile -t pats <<< "${GROUP[$g]}"
  if [ -n "${MUTATION_RESUME:-}" ] && [ -d mutants ]; then
    # mutmut re-runs every mutant named on its command line, results or not: name only the unchecked ones
    mapfile -t pats < <(python scripts/mutation_report.py --unchecked "${pats[@]}")
    [ "${#pats[@]}" -eq 0 ] && { echo "$g: every mutant already checked"; continue; }
    echo "$g: ${#pats[@]} unchecked mutants"
  fi
  # one worker: the development machine has 2 cores shared with other jobs
  mutmut run --max-children "${MUTATION_CHILDREN:-1}" "${pats[@]}" || true
  # keep this group's results: mutmut forgets them when a test covering them changes
  mkdir -p mutants/snapshots
  n=$(ls mutants/snapshots | wc -l)
  mkdir -p "mutants/snapshots/$n-$g" && (cd mutants && find mbptt_mjx -name '*.py.meta' -exec cp --parents {} "snapshots/$n-$g/" \;)
done
all=()
for g in "${ORDER[@]}"; do mapfile -t pats <<< "${GROUP[$g]}"; all+=("${pats[@]}"); done
python scripts/mutation_report.py --out assets/mutation "${all[@]}"
