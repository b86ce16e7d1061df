"""The per-episode table of a run, rebuilt from its recorded messages alone.

Input is the decoded message stream of a bag: SctStatus (/sct/status), EpisodeOutcome
(/sct/episode_outcome), optionally RobotState (/robot/state) and SctAction (/sct/action).
Each episode's row holds the same keys as the learner's episode log (episode, outcome, return,
length, spill, collision, wall_time) plus how often each constraint acted and how many steps
and seconds the episode spent in each SCT state.  This module never imports rclpy.

Rules (the learner's own, so the table agrees with its episode log):

* Steps: the SctStatus messages of the episode up to the first terminated or truncated one,
  one per step index (a repeated step index is a duplicate and counted once).  ``length`` is
  their number, ``return`` the sum of their rewards.
* Outcome: a judgment from the operator (EpisodeOutcome with source 'operator') received
  while the episode was the latest one (before any message of a later episode; the learner
  refuses later ones) decides; else the outcome of the episode's final SctStatus when that
  status ended the episode (OUTCOME_NONE there reads 'aborted'); else the last EpisodeOutcome
  of any source; else 'aborted' (the run stopped in the middle of the episode).
* spill / collision: the outcome is 'spill' / 'collision'.  ``robot_spill`` and
  ``robot_collision`` say whether any RobotState of the episode raised the flag (the spill
  also where an SctStatus says so, SctStatus.robot_spill, for a bag without /robot/state).
* intervention_steps: steps whose action was the person's (SctAction.source).
* steps_in_state: steps after which the FSM was in each state (SctStatus.state), starting
  with 0 for the state the episode began in; constraint_counts: steps in which each named
  constraint acted.
* seconds_in_state: bag receive time split by the state the FSM was in: from the episode's
  first action to its first status in the start state, from each status to the next in that
  status's state.
* wall_time: seconds from the bag's first message to the episode's last message.
"""
from __future__ import annotations

import csv
import dataclasses
import json
from collections.abc import Iterable, Sequence
from pathlib import Path

from ..episode_log import EpisodeRecord

#: EpisodeOutcome.OUTCOME_* values -> the names the learner's episode log uses.
OUTCOME_NAMES: dict[int, str] = {
    0: 'none', 1: 'success', 2: 'spill', 3: 'collision', 4: 'timeout', 5: 'failure',
    6: 'aborted',
}
STATUS_TOPIC = '/sct/status'
OUTCOME_TOPIC = '/sct/episode_outcome'
STATE_TOPIC = '/robot/state'
ACTION_TOPIC = '/sct/action'
#: Keys of the learner's episode log (JSON lines), in its order.
LOG_KEYS = ('episode', 'outcome', 'return', 'length', 'spill', 'collision', 'wall_time')


#: SctAction.SOURCE_PERSON (sct_msgs), without importing the rclpy message classes.
SOURCE_PERSON = 1


def by_person(action) -> bool:
    """Whether a decoded SctAction was the person's (a bag recorded before SctAction had its
    source field holds the policy's actions only)."""
    return int(getattr(action, 'source', 0)) == SOURCE_PERSON


def outcome_name(value: int) -> str:
    """Name of an EpisodeOutcome.OUTCOME_* value; ValueError naming an unknown one."""
    try:
        return OUTCOME_NAMES[int(value)]
    except KeyError:
        raise ValueError(f'unknown EpisodeOutcome outcome value {value!r}') from None


@dataclasses.dataclass
class _Acc:
    episode: int
    first_ns: int
    last_ns: int = 0
    steps: dict = dataclasses.field(default_factory=dict)  # step -> (stamp_ns, status)
    action_ns: dict = dataclasses.field(default_factory=dict)  # step -> first action stamp
    person: set = dataclasses.field(default_factory=set)  # steps whose action was the person's
    operator: object = None
    judged: object = None
    spill_flag: bool = False
    collision_flag: bool = False


def episode_table(messages: Iterable[tuple[str, int, object]]) -> list[EpisodeRecord]:
    """Episode rows, in order of each episode's first message, from (topic, stamp_ns, msg)."""
    accs: dict[int, _Acc] = {}
    bag_start = [None]
    latest = [None]  # episode of the latest status or action: the running episode

    def acc_for(episode, stamp):
        acc = accs.get(episode)
        if acc is None:
            acc = accs[episode] = _Acc(episode, stamp)
        acc.last_ns = max(acc.last_ns, stamp)
        return acc

    for topic, stamp, msg in messages:
        if bag_start[0] is None:
            bag_start[0] = stamp
        if topic == STATUS_TOPIC:
            acc = acc_for(int(msg.episode), stamp)
            acc.steps.setdefault(int(msg.step), (stamp, msg))
            # A bag of an sct_msgs before SctStatus.robot_spill has it from RobotState only.
            acc.spill_flag |= bool(getattr(msg, 'robot_spill', False))
            latest[0] = int(msg.episode)
        elif topic == OUTCOME_TOPIC:
            outcome_name(msg.outcome)  # rejects an unknown value early
            acc = acc_for(int(msg.episode), stamp)
            if msg.outcome != 0:
                acc.judged = msg
                if msg.source == 'operator' and latest[0] in (None, int(msg.episode)):
                    acc.operator = msg
        elif topic == STATE_TOPIC:
            acc = acc_for(int(msg.episode), stamp)
            acc.spill_flag |= bool(msg.spill)
            acc.collision_flag |= bool(msg.collision)
        elif topic == ACTION_TOPIC:
            acc = acc_for(int(msg.episode), stamp)
            if int(msg.step) not in acc.action_ns and by_person(msg):
                acc.person.add(int(msg.step))
            acc.action_ns.setdefault(int(msg.step), stamp)
            latest[0] = int(msg.episode)
    start = bag_start[0] or 0
    return [_record(acc, start) for acc in accs.values() if acc.steps or acc.judged is not None]


def _record(acc: _Acc, bag_start_ns: int) -> EpisodeRecord:
    steps = []
    for step, entry in sorted(acc.steps.items()):
        steps.append((step, entry))
        if entry[1].terminated or entry[1].truncated:
            break
    statuses = [status for _, (_, status) in steps]
    last = statuses[-1] if statuses else None
    ended = last is not None and (last.terminated or last.truncated)
    if acc.operator is not None:
        outcome, judge = outcome_name(acc.operator.outcome), 'operator'
    elif ended:
        outcome, judge = outcome_name(last.outcome), 'status'
        if outcome == 'none':
            outcome = 'aborted'
    elif acc.judged is not None:
        outcome, judge = outcome_name(acc.judged.outcome), acc.judged.source or 'unknown'
    else:
        outcome, judge = 'aborted', 'none'
    constraint_counts: dict[str, int] = {}
    steps_in_state: dict[str, int] = {}
    seconds_in_state: dict[str, float] = {}
    if statuses:
        first_step, (first_ns, first) = steps[0]
        state = first.previous_state or first.state
        steps_in_state[state] = 0
        since = acc.action_ns.get(first_step, first_ns)
        for _, (stamp, status) in steps:
            for name in status.constraints_acted:
                constraint_counts[name] = constraint_counts.get(name, 0) + 1
            spent = max(0, stamp - since) * 1e-9
            seconds_in_state[state] = seconds_in_state.get(state, 0.0) + spent
            state, since = status.state, stamp
            steps_in_state[state] = steps_in_state.get(state, 0) + 1
    return EpisodeRecord(
        episode=acc.episode, outcome=outcome,
        ret=float(sum(float(s.reward) for s in statuses)), length=len(statuses),
        spill=outcome == 'spill', collision=outcome == 'collision',
        wall_time=(acc.last_ns - bag_start_ns) * 1e-9, judge=judge,
        template=last.template_name if last is not None else '',
        constraint_steps=sum(1 for s in statuses if s.constraint_active),
        constraint_counts=constraint_counts, steps_in_state=steps_in_state,
        seconds_in_state=seconds_in_state, final_state=last.state if last is not None else '',
        robot_spill=acc.spill_flag, robot_collision=acc.collision_flag,
        start_time=acc.first_ns * 1e-9,
        intervention_steps=sum(1 for step, _ in steps if step in acc.person),
        missing_actions=sum(1 for step, _ in steps if step not in acc.action_ns))


def episode_table_from_bag(bag) -> list[EpisodeRecord]:
    """The episode table of a recorded run (reads a cut-short bag up to its last chunk)."""
    from .reader import iter_decoded
    return episode_table(iter_decoded(bag, (STATUS_TOPIC, OUTCOME_TOPIC, STATE_TOPIC,
                                            ACTION_TOPIC)))


def write_jsonl(records: Sequence[EpisodeRecord], path) -> None:
    """One JSON object per episode (the learner's log keys first)."""
    with Path(path).open('w') as f:
        for record in records:
            f.write(json.dumps(record.to_dict(every_field=True)) + '\n')


def write_csv(records: Sequence[EpisodeRecord], path) -> None:
    """The episode table as CSV; per-constraint and per-state columns are flattened."""
    constraints = sorted({k for r in records for k in r.constraint_counts})
    states = sorted({k for r in records for k in r.steps_in_state})
    header = [*LOG_KEYS, 'judge', 'template', 'constraint_steps',
              *[f'constraint:{c}' for c in constraints], *[f'steps:{s}' for s in states],
              *[f'seconds:{s}' for s in states], 'final_state']
    with Path(path).open('w', newline='') as f:
        out = csv.writer(f)
        out.writerow(header)
        for r in records:
            row = r.to_dict(every_field=True)
            out.writerow([row[k] for k in LOG_KEYS] + [
                r.judge, r.template, r.constraint_steps,
                *[r.constraint_counts.get(c, 0) for c in constraints],
                *[r.steps_in_state.get(s, 0) for s in states],
                *[f'{r.seconds_in_state.get(s, 0.0):.6f}' for s in states], r.final_state])


def read_episode_log(path) -> list[dict]:
    """The learner's episode log (JSON lines); ValueError naming a malformed line."""
    rows = []
    for number, line in enumerate(Path(path).read_text().splitlines(), 1):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except json.JSONDecodeError as exc:
            raise ValueError(f'{path}:{number}: not JSON ({exc.msg})') from None
        missing = [k for k in ('episode', 'outcome') if k not in row]
        if missing:
            raise ValueError(f'{path}:{number}: missing keys {missing}')
        rows.append(row)
    return rows


def compare_with_log(records: Sequence[EpisodeRecord], log_rows: Sequence[dict],
                     return_tol: float = 1e-6) -> list[str]:
    """Disagreements between the bag's table and the learner's log ([] when they agree).

    Compared per episode id: outcome, length, spill, collision and (where the log has them)
    steps_in_state and constraint_counts exactly, return within `return_tol` (relative); an
    episode in one and not the other is a disagreement.
    """
    problems = []
    bag = {r.episode: r for r in records}
    log = {int(row['episode']): row for row in log_rows}
    for episode in sorted(set(bag) | set(log)):
        if episode not in bag:
            problems.append(f'episode {episode}: in the log, not in the bag')
            continue
        if episode not in log:
            problems.append(f'episode {episode}: in the bag, not in the log')
            continue
        r, row = bag[episode], log[episode]
        if r.outcome != row['outcome']:
            problems.append(f'episode {episode}: outcome {r.outcome!r} (bag) vs '
                            f'{row["outcome"]!r} (log)')
        for key, value in (('length', r.length), ('spill', r.spill),
                           ('collision', r.collision), ('steps_in_state', r.steps_in_state),
                           ('constraint_counts', r.constraint_counts),
                           ('intervention_steps', r.intervention_steps)):
            if key in row and row[key] != value:
                problems.append(f'episode {episode}: {key} {value!r} (bag) vs '
                                f'{row[key]!r} (log)')
        if 'return' in row:
            expected = float(row['return'])
            if abs(r.ret - expected) > return_tol * max(1.0, abs(expected)):
                problems.append(f'episode {episode}: return {r.ret!r} (bag) vs '
                                f'{expected!r} (log)')
    return problems
