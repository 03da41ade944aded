# SPDX-License-Identifier: Apache-2.0
"""Whole-chain regression: replay a session, compare with its golden run, or re-bless it.

Compare (exit 1 on a change): chain_regress --golden bags/operator_session_golden
Re-bless after an intended change: chain_regress --golden bags/operator_session_golden --bless

Like the main job, each run leases a free ROS domain of its own (ROS_DOMAIN_ID, where set,
wins) and prints it with the result.
"""
import argparse
from pathlib import Path
import sys

from rov_teleop_bringup.chain import (
    ChainConfig,
    ChainError,
    ChainRun,
    default_session,
    stderr_progress,
)
from rov_teleop_bringup.golden import compare, load_series, report, write_golden


def main(args: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog='chain_regress',
        description='Replay an operator session through the whole chain and compare what '
                    'it produced with the golden recording (or re-bless the golden).')
    parser.add_argument('--session', type=Path, default=None,
                        help='session bag (default: the bundled operator_session)')
    parser.add_argument('--golden', type=Path, required=True, help='golden run bag folder')
    parser.add_argument('--bless', action='store_true',
                        help='write this run as the new golden instead of comparing')
    parser.add_argument('--composed', action='store_true',
                        help='run all nodes in one process on one executor')
    parser.add_argument('--out', type=Path, default=Path('out/chain_regress'))
    opts = parser.parse_args(sys.argv[1:] if args is None else args)
    session = opts.session or default_session()
    config = ChainConfig(session=session, out_dir=opts.out, composed=opts.composed)
    run = ChainRun(config, progress=stderr_progress)
    try:
        bag = run.run()
    except ChainError as err:
        sys.exit(f'chain_regress: {err}')
    print(f'ROS domain {run.domain_id} ({run.domain_source}); bridge respawns '
          f'{run.bridge_respawns}')
    if opts.bless:
        count = write_golden(bag, opts.golden)
        print(f'blessed {opts.golden} from this run ({count} messages)')
        return
    results = compare(load_series(opts.golden), load_series(bag))
    print(report(results))
    failed = [r.topic for r in results if not r.passed]
    if failed:
        sys.exit(f'chain_regress: behaviour changed on {", ".join(failed)} '
                 f'(run bag kept at {bag}; re-bless with --bless if intended)')
    print('chain_regress: the run matches the golden recording')


if __name__ == '__main__':
    main()
