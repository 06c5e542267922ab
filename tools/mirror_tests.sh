#!/bin/bash
# Move the test files so that tests mirror the package: tests/<package path>/test_<module>[_<aspect>].py, so a
# module's tests are found by its name; package-wide checks (layers, API, imports, install, docs) stay in tests/.
# Only `git mv` plus the fixes the moves need: each new directory gets an __init__.py (tests/ is a package, so
# equal basenames in two directories do not clash); relative imports between test modules become absolute
# (`from tests.conftest import ...`); `Path(__file__).parents[1]` (the repository) and `Path(__file__).parent`
# (tests/) get one level more per directory; and every mention `tests/<old>.py` in tracked text files names the
# new path (not in CHANGELOG.md, which is history, nor in $MIRROR_KEEP, by default src/unimarch/sim/kernels: a
# comment edited there changes the kernel cache key and collides with kernel work on other branches; run with
# MIRROR_KEEP= to update those mentions too). Last, ruff sorts the import blocks the new absolute imports
# joined (`ruff check --fix --select I001`, not a reformat). Re-runnable after a merge: a pair whose old file
# is gone is skipped.
#   usage: tools/mirror_tests.sh            (from the repository's top; RUFF=path/to/ruff, default .venv/bin/ruff)
set -euo pipefail
cd "$(git rev-parse --show-toplevel)"
MIRROR_KEEP=${MIRROR_KEEP-src/unimarch/sim/kernels}
RUFF=${RUFF:-.venv/bin/ruff}
keep=()
[ -z "$MIRROR_KEEP" ] || keep=(":!$MIRROR_KEEP")

MOVES="
test_agent                 model/test_agent
test_avoidance             model/test_avoidance
test_avoidance_sim         model/test_avoidance_simulated
test_baselines             model/test_baselines
test_expression            model/test_expression
test_expression_depth      model/test_expression_depth
test_laws                  model/test_laws
test_models                model/test_unicycle
test_references            model/test_paths
test_waypoint_stop         model/test_paths_waypoint_stop
test_graphs                model/test_graph
test_graphs_properties     model/test_graph_properties
test_analysis              theory/test_error_dynamics
test_analysis_simulation   theory/test_error_dynamics_simulated
test_graphs_analysis       theory/test_error_dynamics_graphs
test_gain_design           theory/test_gain_design
test_paper_check           theory/test_paper_check
test_simulate              sim/test_simulate
test_methods               sim/test_methods
test_engine                sim/test_batch
test_budget_memory         sim/test_budget_memory
test_held_input            sim/test_held_input
test_progress              sim/test_progress
test_proximity             sim/test_proximity
test_rule16_continuous     sim/test_continuous_rule16
test_testbed               sim/test_testbed
test_wheel_limit           sim/test_testbed_wheel_limit
test_metrics_vocabulary    sim/test_metrics_vocabulary
test_engine_metrics        sim/kernels/test_metrics
test_kernel_cache          sim/kernels/test_cache
test_first_run             sim/kernels/test_notice
test_kernels_law           sim/kernels/test_law
test_physics_plant         sim/physics/test_plant
test_compiled_law          sim/test_compiled_law
test_scenario              config/test_scenario
test_scenario_text         config/test_scenario_text
test_testbed_scenario      config/test_scenario_testbed
test_contacts_viz          viz/test_contacts
test_figure_links          viz/test_figures_links
test_plots                 viz/test_figures
test_plots_animation       viz/test_animation
test_plots_cli             viz/test_report
test_plots_layout          viz/test_layout
test_report_physics_section viz/test_reproduction_report
test_physics_animate3d     viz/test_animation3d
test_interrupt             viz/test_files_interrupt
test_study_run             study/test_run
test_sweep                 study/test_sweep
test_compare               study/test_compare
test_orientation_claim     study/test_compare_orientation_claim
test_paper                 study/test_reproduce
test_physics_runs          study/test_physics
test_debris                study/test_output_debris
test_cli                   cli/test_main
test_cli_analyze           cli/test_analyze
test_cli_messages          cli/test_common
test_from_rest             cli/test_run_from_rest
test_live_agents           live/test_agents
test_live_compiled         live/test_agents_compiled
test_live_bridge           live/test_controller_bridge
test_live_loop             live/test_controller
test_live_discovery        live/test_transport_discovery
test_live_transport        live/test_transport
test_live_encoding         live/test_cdr
test_live_small            live/test_small_fixes
test_live_end_of_run       live/test_session_end_of_run
test_live_run              live/test_session
test_live_estop            live/test_estop
test_live_score            live/test_score
test_physics_live_world    live/test_physics_world
test_live_plant            live/test_session_plant
test_closest_pair_oracle   sim/kernels/test_metrics_closest_pair
"

moved=()
while read -r old new; do
    [ -n "$old" ] || continue
    [ -f "tests/$old.py" ] || { echo "skip: tests/$old.py is not there"; continue; }
    dir=$(dirname "tests/$new.py")
    mkdir -p "$dir"
    d=$dir
    while [ "$d" != tests ]; do
        [ -f "$d/__init__.py" ] || { : > "$d/__init__.py"; git add "$d/__init__.py"; }
        d=$(dirname "$d")
    done
    git mv "tests/$old.py" "tests/$new.py"
    moved+=("$old $new")
done <<< "$MOVES"

# imports between test modules: absolute, under their new names
files=$(git ls-files 'tests/*.py' 'tests/**/*.py')
for f in $files; do
    sed -i -E 's/^(\s*)from \.(conftest|analysis_helpers|browser) import/\1from tests.\2 import/' "$f"
done
for pair in "${moved[@]}"; do
    read -r old new <<< "$pair"
    dotted=${new//\//.}
    for f in $files; do
        sed -i -E "s/^(\s*)from (\.|tests\.)$old import/\1from tests.$dotted import/" "$f"
    done
done

# paths from a moved file: one level more per directory
for pair in "${moved[@]}"; do
    read -r old new <<< "$pair"
    f="tests/$new.py"
    depth=$(( $(echo "$new" | tr -cd '/' | wc -c) + 1 ))
    sed -i -E "s/(Path\(__file__\)(\.resolve\(\))?)\.parents\[1\]/\1.parents[$depth]/g; \
               s/(Path\(__file__\)(\.resolve\(\))?)\.parent \//\1.parents[$(( depth - 1 ))] \//g" "$f"
done

# mentions of the old paths in tracked text files
for pair in "${moved[@]}"; do
    read -r old new <<< "$pair"
    { git grep -lF "tests/$old.py" -- ':!tools/mirror_tests.sh' ':!CHANGELOG.md' "${keep[@]}" || true; } | while read -r f; do
        sed -i "s#tests/$old\.py#tests/$new.py#g" "$f"
    done
done
"$RUFF" check --fix --select I001 --quiet tests
echo "moved ${#moved[@]} files"
