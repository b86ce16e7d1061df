"""The ROS-free bag library: types, writing, crash tolerance, episode table, plots, replay."""
import dataclasses
import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from rosbags.rosbag2 import Reader

from sct_learner.bags import (GRAPH_TOPICS, BagError, BagWriter, WriterParams,
                              build_typestore, default_typestore, episode_table,
                              episode_table_from_bag, is_complete, iter_decoded, iter_messages,
                              open_bag, recover, topic_counts)
from sct_learner.bags import analyze
from sct_learner.bags.episodes import compare_with_log, read_episode_log
from sct_learner.bags.plots import group_curve, plot_learning_curves, trailing_mean
from sct_learner.bags.reader import BagMessage, complete_records_end, storage_files
from sct_learner.bags.replay import ReplayParams, replay_schedule
from sct_learner.bags.synthetic import (SyntheticParams, synthetic_run, to_cdr,
                                        typestore_with_definition, write_stream)
from sct_learner.bags.typestore import (bag_converter, convert_message, ensure_type,
                                        package_msg_dir)

OUTCOME_NAMES = {1: 'success', 2: 'spill', 3: 'collision', 4: 'timeout'}


def assert_msg_equal(a, b, path='msg'):
    """Field-by-field equality of two rosbags messages (numpy arrays compared exactly)."""
    if dataclasses.is_dataclass(a):
        assert type(a).__name__ == type(b).__name__, path
        for field in dataclasses.fields(a):
            assert_msg_equal(getattr(a, field.name), getattr(b, field.name),
                             f'{path}.{field.name}')
    elif isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        assert np.array_equal(np.asarray(a), np.asarray(b)), path
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            assert_msg_equal(x, y, f'{path}[{i}]')
    else:
        assert a == b, f'{path}: {a!r} != {b!r}'


def stream(episodes=3, max_steps=12, seed=0):
    return list(synthetic_run(np.random.default_rng(seed),
                              SyntheticParams(episodes=episodes, max_steps=max_steps)))


def write_bag(path, messages, params=None, close=True):
    bag = BagWriter(path, params)
    bag.open()
    for topic, msgtype in GRAPH_TOPICS.items():
        bag.add_topic(topic, msgtype)
    for i, m in enumerate(messages):
        bag.write(m.topic, 1_000_000_000 + 1_000_000 * i, to_cdr(m))
    if close:
        bag.close()
    return bag


def expected_log(messages):
    """The episode log a learner writes for a stream, computed the way SctGymEnv does it.

    Outcome from the status that ends the episode, return = sum of the step rewards, length
    = steps, steps_in_state = {start state: 0} + one per step for the state after it,
    constraint_counts = one per step per acted constraint.
    """
    rows = {}
    for m in messages:
        if m.topic != '/sct/status':
            continue
        s = m.msg
        row = rows.get(m.episode)
        if row is None:
            row = rows[m.episode] = {'episode': m.episode, 'outcome': 'aborted', 'return': 0.0,
                                     'length': 0, 'steps_in_state': {s.previous_state: 0},
                                     'constraint_counts': {}}
        row['return'] += s.reward
        row['length'] += 1
        row['steps_in_state'][s.state] = row['steps_in_state'].get(s.state, 0) + 1
        for name in s.constraints_acted:
            row['constraint_counts'][name] = row['constraint_counts'].get(name, 0) + 1
        if s.terminated or s.truncated:
            row['outcome'] = OUTCOME_NAMES.get(s.outcome, 'aborted')
    for row in rows.values():
        row['spill'] = row['outcome'] == 'spill'
        row['collision'] = row['outcome'] == 'collision'
        row['wall_time'] = 0.0
    return list(rows.values())


# -- message types ------------------------------------------------------------------------------
def test_registered_sct_types_hash_like_rosidl():
    """rosbags' RIHS01 of every sct_msgs type equals the hash rosidl generated at build time."""
    store = default_typestore()
    msg_dir = package_msg_dir('sct_msgs')
    names = sorted(p.stem for p in msg_dir.glob('*.msg'))
    assert names == ['EpisodeOutcome', 'RobotState', 'SctAction', 'SctStatus']
    for name in names:
        described = json.loads((msg_dir / f'{name}.json').read_text())
        assert store.hash_rihs01(f'sct_msgs/msg/{name}') == \
            described['type_hashes'][0]['hash_string'], name


def test_ensure_type_loads_other_packages_and_names_unknown_types():
    store = default_typestore()
    assert ensure_type(store, 'geometry_msgs/PoseStamped') == 'geometry_msgs/msg/PoseStamped'
    with pytest.raises(ValueError, match='no_such_pkg'):
        ensure_type(store, 'no_such_pkg/msg/Thing')
    with pytest.raises(ValueError, match='not of the form'):
        ensure_type(store, 'PoseStamped')


# -- writing and reading ------------------------------------------------------------------------
def test_round_trip_counts_values_and_metadata(tmp_path):
    messages = stream()
    write_bag(tmp_path / 'run', messages)
    bag = tmp_path / 'run'
    assert is_complete(bag)
    assert sorted(p.name for p in bag.iterdir()) == ['metadata.yaml', 'run.mcap']
    sent = {}
    for m in messages:
        sent[m.topic] = sent.get(m.topic, 0) + 1
    assert topic_counts(bag) == sent
    # rosbags' own reader agrees with metadata.yaml and finds the stored definitions.
    with Reader(bag) as reader:
        assert reader.message_count == len(messages)
        topics = reader.topics
        assert {t: i.msgcount for t, i in topics.items()} == sent
        assert {t: i.msgtype for t, i in topics.items()} == GRAPH_TOPICS
        assert 'uint8 OUTCOME_SPILL=2' in topics['/sct/episode_outcome'].msgdef.data
    decoded = list(iter_decoded(bag))
    assert len(decoded) == len(messages)
    for m, (topic, _, msg) in zip(messages, decoded):
        assert topic == m.topic
        assert_msg_equal(m.msg, msg)


def older_status_store():
    """The typestore of an sct_msgs whose SctStatus lacks its last field."""
    text = (package_msg_dir('sct_msgs') / 'SctStatus.msg').read_text()
    assert text.rstrip().endswith('uint32 messages_dropped')
    return typestore_with_definition('sct_msgs/msg/SctStatus',
                                     text.replace('uint32 messages_dropped', ''))


def test_a_bag_recorded_with_another_definition_of_a_message_reads_as_it_was_written(tmp_path):
    old = older_status_store()
    messages = stream(episodes=4, max_steps=10, seed=3)
    bag = write_stream(tmp_path / 'old', messages, old)
    raw = next(m.data for m in iter_messages(bag) if m.topic == '/sct/status')
    with pytest.raises(Exception, match='SctStatus'):   # the installed definition cannot
        default_typestore().deserialize_cdr(raw, 'sct_msgs/msg/SctStatus')
    decoded = list(iter_decoded(bag))
    assert len(decoded) == len(messages)
    for m, (topic, _, msg) in zip(messages, decoded):
        assert topic == m.topic
        if topic == '/sct/status':
            assert not hasattr(msg, 'messages_dropped')
            for f in dataclasses.fields(msg):
                assert_msg_equal(getattr(m.msg, f.name), getattr(msg, f.name), f.name)
        else:
            assert_msg_equal(m.msg, msg)
    table = episode_table_from_bag(bag)
    assert len(table) == 4 and not compare_with_log(table, expected_log(messages))


def test_a_message_of_another_definition_converts_to_the_installed_one(tmp_path):
    old = older_status_store()
    messages = stream(episodes=2, max_steps=6, seed=4)
    bag = write_stream(tmp_path / 'old', messages, old)
    store = default_typestore()
    with open_bag(bag) as reader:
        conns = {c.topic: c for c in reader.connections}
    status = conns['/sct/status']
    convert, filled, dropped = bag_converter(store, status.msgtype, status.msgdef.data)
    assert filled == ('messages_dropped',) and dropped == ()
    outcome = conns['/sct/episode_outcome']                       # recorded as installed
    assert bag_converter(store, outcome.msgtype, outcome.msgdef.data) is None
    # A type no installed package defines is published as recorded.
    assert bag_converter(build_typestore(), 'no_such_pkg/msg/Thing', 'int32 a\n') is None
    sent = [m for m in messages if m.topic == '/sct/status']
    got = [store.deserialize_cdr(convert(m.data), 'sct_msgs/msg/SctStatus')
           for m in iter_messages(bag) if m.topic == '/sct/status']
    assert len(got) == len(sent)
    for m, msg in zip(sent, got):
        assert msg.messages_dropped == 0
        assert_msg_equal(dataclasses.replace(m.msg, messages_dropped=0), msg)
    # The other way round: a recording with a field the installed type lacks drops it.
    back = convert_message(got[0], old, 'sct_msgs/msg/SctStatus')
    assert not hasattr(back, 'messages_dropped') and back.reward == got[0].reward


def test_metadata_is_written_at_open_and_marks_a_bag_in_progress(tmp_path):
    bag = BagWriter(tmp_path / 'live')
    bag.open()
    assert (tmp_path / 'live' / 'metadata.yaml').is_file()
    bag.add_topic('/sct/status', 'sct_msgs/msg/SctStatus')
    assert not is_complete(tmp_path / 'live')
    with pytest.raises(ValueError, match='/not/added'):
        bag.write('/not/added', 1, b'')
    with pytest.raises(ValueError, match='already recorded as'):
        bag.add_topic('/sct/status', 'sct_msgs/msg/SctAction')
    bag.close()
    assert is_complete(tmp_path / 'live')
    with pytest.raises(ValueError, match='chunk_bytes'):
        WriterParams(chunk_bytes=0)


def test_timestamps_are_kept_non_decreasing(tmp_path):
    messages = stream(episodes=3, max_steps=3)
    bag = BagWriter(tmp_path / 'b').open()
    bag.add_topic('/sct/action', GRAPH_TOPICS['/sct/action'])
    actions = [m for m in messages if m.topic == '/sct/action'][:3]
    for stamp, m in zip((50, 40, 60), actions):
        bag.write(m.topic, stamp, to_cdr(m))
    bag.close()
    assert [m.stamp_ns for m in iter_messages(tmp_path / 'b')] == [50, 50, 60]


# -- crash tolerance ----------------------------------------------------------------------------
KILLED_WRITER = textwrap.dedent('''
    import os, signal, sys
    import numpy as np
    from sct_learner.bags import BagWriter, WriterParams, GRAPH_TOPICS
    from sct_learner.bags.synthetic import SyntheticParams, synthetic_run, to_cdr
    messages = list(synthetic_run(np.random.default_rng(3), SyntheticParams(episodes=4,
                                                                         max_steps=15)))
    bag = BagWriter(sys.argv[1], WriterParams(chunk_bytes=1 << 30)).open()
    for topic, msgtype in GRAPH_TOPICS.items():
        bag.add_topic(topic, msgtype)
    flushed = 0
    for i, m in enumerate(messages):
        bag.write(m.topic, 1_000 + i, to_cdr(m))
        if m.topic == '/sct/episode_outcome' and m.episode == 3:
            bag.flush()
            flushed = i + 1
    print(flushed, len(messages), flush=True)
    bag._writer.storage.bio.flush()  # a partial, unflushed chunk would be cut too
    os.kill(os.getpid(), signal.SIGKILL)
''')


def test_killed_writer_leaves_a_bag_with_every_flushed_message(tmp_path):
    bag = tmp_path / 'killed'
    done = subprocess.run([sys.executable, '-c', KILLED_WRITER, str(bag)],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == -9, done.stderr
    flushed, total = map(int, done.stdout.split())
    assert 0 < flushed < total
    assert not is_complete(bag)
    expected = list(synthetic_run(np.random.default_rng(3), SyntheticParams(episodes=4,
                                                                           max_steps=15)))
    # Read through open_bag without changing the bag on disk.
    size = storage_files(bag)[0].stat().st_size
    decoded = list(iter_decoded(bag))
    assert storage_files(bag)[0].stat().st_size == size
    assert len(decoded) == flushed
    for m, (topic, _, msg) in zip(expected, decoded):
        assert topic == m.topic
        assert_msg_equal(m.msg, msg)
    table = episode_table_from_bag(bag)
    assert [r.episode for r in table] == [1, 2, 3]
    assert [(r.episode, r.outcome, r.length) for r in table] == [
        (row['episode'], row['outcome'], row['length'])
        for row in expected_log(expected[:flushed])]
    # Repair in place: a complete, indexed bag with the same messages.
    assert recover(bag) == bag
    assert is_complete(bag)
    assert sorted(p.name for p in bag.iterdir()) == ['killed.mcap', 'metadata.yaml']
    assert not list(tmp_path.glob('.killed*'))
    with Reader(bag) as reader:
        assert reader.message_count == flushed
        assert reader.topics['/sct/status'].msgtype == 'sct_msgs/msg/SctStatus'
    assert [m.topic for m in iter_messages(bag)] == [m.topic for m in expected[:flushed]]


def test_writer_killed_before_its_first_flush_leaves_an_empty_bag_with_its_topics(tmp_path):
    code = textwrap.dedent('''
        import os, signal, sys
        from sct_learner.bags import BagWriter, GRAPH_TOPICS
        bag = BagWriter(sys.argv[1]).open()
        for topic, msgtype in GRAPH_TOPICS.items():
            bag.add_topic(topic, msgtype)
        bag.write('/sct/action', 5, b'never flushed')
        os.kill(os.getpid(), signal.SIGKILL)
    ''')
    bag = tmp_path / 'early'
    done = subprocess.run([sys.executable, '-c', code, str(bag)], capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == -9, done.stderr
    with open_bag(bag) as reader:
        assert {t: i.msgtype for t, i in reader.topics.items()} == GRAPH_TOPICS
        assert reader.message_count == 0
    assert recover(bag) == bag and is_complete(bag)
    assert topic_counts(bag) == {}


@pytest.mark.parametrize('cut_fraction', [0.0, 0.05, 0.13, 0.37, 0.5, 0.71, 0.93, 0.999])
def test_cut_file_keeps_exactly_the_complete_chunks(tmp_path, cut_fraction):
    """Truncating the MCAP anywhere keeps the messages of every chunk that ends before the cut."""
    from rosbags.rosbag2.storage_mcap import McapReader
    messages = stream(episodes=3, max_steps=10, seed=5)
    src = tmp_path / 'full'
    write_bag(src, messages, WriterParams(chunk_bytes=2048))
    mcap = storage_files(src)[0]
    index = McapReader(mcap)
    index.open()
    chunks = [(c.chunk_start_offset + c.chunk_length, sum(c.channel_count.values()))
              for c in index.chunks]
    index.close()
    assert len(chunks) > 5
    data = mcap.read_bytes()
    summary_start = int.from_bytes(data[-37 + 9:-37 + 17], 'little')
    cut = tmp_path / 'cut'
    cut.mkdir()
    (cut / 'metadata.yaml').write_bytes((src / 'metadata.yaml').read_bytes())
    keep = 43 + int((summary_start - 43) * cut_fraction)  # 43: magic and header record
    (cut / 'full.mcap').write_bytes(data[:keep])
    assert complete_records_end(cut / 'full.mcap') <= keep
    expected = sum(n for chunk_end, n in chunks if chunk_end <= keep)
    kept = list(iter_messages(cut))
    assert len(kept) == expected
    assert [m.topic for m in kept] == [m.topic for m in messages[:expected]]
    assert [m.data for m in kept] == [to_cdr(m) for m in messages[:expected]]


def test_open_bag_names_what_is_wrong(tmp_path):
    with pytest.raises(BagError, match='does not exist'):
        with open_bag(tmp_path / 'nothing'):
            pass
    (tmp_path / 'empty').mkdir()
    with pytest.raises(BagError, match='no MCAP'):
        with open_bag(tmp_path / 'empty'):
            pass
    (tmp_path / 'junk').mkdir()
    (tmp_path / 'junk' / 'junk.mcap').write_bytes(b'not an mcap file at all')
    with pytest.raises(BagError, match='bad magic'):
        with open_bag(tmp_path / 'junk'):
            pass


# -- episode table ------------------------------------------------------------------------------
def test_episode_table_matches_the_stream():
    messages = stream(episodes=8, max_steps=20, seed=11)
    table = episode_table((m.topic, i, m.msg) for i, m in enumerate(messages))
    log = expected_log(messages)
    assert not compare_with_log(table, log)
    assert [r.outcome for r in table] == [
        OUTCOME_NAMES[m.msg.outcome] for m in messages if m.topic == '/sct/episode_outcome']
    for record in table:
        statuses = [m.msg for m in messages if m.topic == '/sct/status'
                    and m.episode == record.episode]
        assert record.constraint_steps == sum(s.constraint_active for s in statuses)
        assert sum(record.steps_in_state.values()) == record.length == len(statuses)
        assert record.final_state == statuses[-1].state
        assert record.template == 'pouring' and record.judge == 'status'
        assert record.robot_spill == (record.outcome == 'spill')
        assert record.robot_collision == (record.outcome == 'collision')
        # Stamps are message indices (ns): the seconds cover first action .. last status.
        first_action = next(i for i, m in enumerate(messages)
                            if m.topic == '/sct/action' and m.episode == record.episode)
        last_status = max(i for i, m in enumerate(messages)
                          if m.topic == '/sct/status' and m.episode == record.episode)
        assert sum(record.seconds_in_state.values()) == pytest.approx(
            (last_status - first_action) * 1e-9)
        assert set(record.seconds_in_state) == set(record.steps_in_state)


def test_episode_table_takes_the_spill_flag_from_the_status_without_robot_states():
    messages = stream(episodes=8, max_steps=20, seed=11)
    spilled = {m.episode for m in messages if m.topic == '/sct/episode_outcome'
               and m.msg.outcome == 2}
    assert spilled and len(spilled) < 8
    no_states = [m for m in messages if m.topic != '/robot/state']
    table = episode_table((m.topic, i, m.msg) for i, m in enumerate(no_states))
    assert {r.episode for r in table if r.robot_spill} == spilled
    assert not any(r.robot_collision for r in table)       # only RobotState says that one


def test_episode_table_counts_steps_whose_action_the_bag_lacks():
    messages = stream(episodes=3, max_steps=20, seed=5)
    full = episode_table((m.topic, i, m.msg) for i, m in enumerate(messages))
    assert all(r.missing_actions == 0 for r in full)
    # A recorder that matched the learner late: the first 7 actions of episode 1 are missing.
    late = [m for m in messages if not (m.topic == '/sct/action' and m.episode == 1
                                        and m.msg.step < 7)]
    table = episode_table((m.topic, i, m.msg) for i, m in enumerate(late))
    early = sum(1 for m in messages if m.topic == '/sct/status' and m.episode == 1
                and m.msg.step < 7)
    assert early > 0
    assert [r.missing_actions for r in table] == [early, 0, 0]


def _with(msg, **fields):
    return dataclasses.replace(msg, **fields)


def test_episode_table_rules_for_judges_duplicates_and_cut_runs():
    messages = stream(episodes=4, max_steps=20, seed=2)
    log = expected_log(messages)
    assert log[3]['length'] > 3
    statuses = [i for i, m in enumerate(messages) if m.topic == '/sct/status']
    outcomes = [i for i, m in enumerate(messages) if m.topic == '/sct/episode_outcome']
    edited = list(messages)
    # Episode 1: a duplicate status counts once.
    edited.insert(statuses[1], messages[statuses[1]])
    shift = 1
    # Episode 2: the operator's judgment overrides the engine's final status.
    i = outcomes[1] + shift
    verdict = 'failure' if log[1]['outcome'] != 'failure' else 'success'
    code = {v: k for k, v in OUTCOME_NAMES.items()} | {'failure': 5}
    edited[i] = dataclasses.replace(edited[i], msg=_with(edited[i].msg, source='operator',
                                                         outcome=code[verdict]))
    # An operator judgment of episode 1 arriving once episode 2 runs is refused (as the
    # learner does).
    late = next(j for j, m in enumerate(edited) if m.episode == 2 and m.topic == '/sct/action')
    edited.insert(late + 1, dataclasses.replace(edited[i], episode=1, msg=_with(
        edited[i].msg, episode=1, source='operator', outcome=5)))
    # Episode 3: the final status did not end the episode; the sim's judgment decides.
    last3 = max(j for j, m in enumerate(edited) if m.topic == '/sct/status' and m.episode == 3)
    sim3 = next(m for m in edited if m.topic == '/sct/episode_outcome' and m.episode == 3)
    edited[last3] = dataclasses.replace(edited[last3], msg=_with(
        edited[last3].msg, terminated=False, truncated=False, outcome=0))
    # Episode 4: cut after its third step, no judgment.
    cut = next(j for j, m in enumerate(edited)
               if m.episode == 4 and m.step == 3 and m.topic == '/sct/action')
    table = episode_table((m.topic, j, m.msg) for j, m in enumerate(edited[:cut]))
    assert [r.episode for r in table] == [1, 2, 3, 4]
    assert not compare_with_log(table[:1], log[:1])
    assert (table[1].outcome, table[1].judge) == (verdict, 'operator')
    assert (table[2].outcome, table[2].judge) == (OUTCOME_NAMES[sim3.msg.outcome], 'sim')
    assert (table[3].outcome, table[3].judge, table[3].length) == ('aborted', 'none', 3)
    # A status that ends the episode with OUTCOME_NONE reads 'aborted', like the learner.
    edited[last3] = dataclasses.replace(edited[last3], msg=_with(
        edited[last3].msg, terminated=True, outcome=0))
    table = episode_table((m.topic, j, m.msg) for j, m in enumerate(edited))
    assert (table[2].outcome, table[2].judge) == ('aborted', 'status')
    with pytest.raises(ValueError, match='99'):
        episode_table([('/sct/episode_outcome', 0, _with(sim3.msg, outcome=99))])


def test_compare_with_log_reports_each_disagreement():
    messages = stream(episodes=4, max_steps=10, seed=4)
    table = episode_table((m.topic, i, m.msg) for i, m in enumerate(messages))
    log = expected_log(messages)
    log[1]['outcome'] = 'failure' if log[1]['outcome'] != 'failure' else 'success'
    log[2]['length'] += 1
    log[3]['return'] += 1.0
    del log[0]
    problems = compare_with_log(table, log)
    assert len(problems) == 4
    assert any('episode 1' in p and 'not in the log' in p for p in problems)
    assert any('episode 2' in p and 'outcome' in p for p in problems)
    assert any('episode 3' in p and 'length' in p for p in problems)
    assert any('episode 4' in p and 'return' in p for p in problems)


# -- plots and the analyze command ---------------------------------------------------------------
def test_trailing_mean_and_group_curve():
    assert np.allclose(trailing_mean(np.array([1, 0, 1, 1]), 2), [1, 0.5, 0.5, 1])
    with pytest.raises(ValueError, match='window'):
        trailing_mean(np.ones(3), 0)
    table = episode_table((m.topic, i, m.msg) for i, m in enumerate(stream(6, 8, 1)))
    other = episode_table((m.topic, i, m.msg) for i, m in enumerate(stream(4, 8, 2)))
    x, mean, std = group_curve([table, other], 'success', window=3)
    assert list(x) == [1, 2, 3, 4, 5, 6]
    a = trailing_mean(np.array([r.outcome == 'success' for r in table], float), 3)
    b = trailing_mean(np.array([r.outcome == 'success' for r in other], float), 3)
    assert np.allclose(mean[:4], (a[:4] + b[:4]) / 2)
    assert np.allclose(std[:4], np.abs(a[:4] - b[:4]) / 2)
    assert np.allclose(mean[4:], a[4:]) and np.allclose(std[4:], 0)


def test_analyze_writes_tables_and_curves_and_checks_a_log(tmp_path, capsys):
    runs = []
    for seed in (1, 2):
        messages = stream(episodes=5, max_steps=10, seed=seed)
        write_bag(tmp_path / f'run{seed}', messages)
        log = tmp_path / f'run{seed}.log.jsonl'
        log.write_text(''.join(json.dumps(row) + '\n' for row in expected_log(messages)))
        runs.append(log)
    out = tmp_path / 'analysis'
    rc = analyze.main(['analyze', str(tmp_path / 'run1'), str(tmp_path / 'run2'), '-o',
                       str(out), '-w', '3', '--compare', str(runs[0]), '--compare',
                       str(runs[1]), '--table'])
    text = capsys.readouterr().out
    assert rc == 0, text
    assert 'agrees with' in text
    assert (out / 'learning_curves.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    rows = read_episode_log(out / 'run1.episodes.jsonl')
    assert [r['outcome'] for r in rows] == [r['outcome'] for r in read_episode_log(runs[0])]
    assert list(rows[0])[:7] == ['episode', 'outcome', 'return', 'length', 'spill',
                                 'collision', 'wall_time']
    assert (out / 'run1.episodes.csv').read_text().startswith('episode,outcome,return')
    # A log that disagrees makes the command fail and say where.
    bad = read_episode_log(runs[0])
    bad[0]['outcome'] = 'collision' if bad[0]['outcome'] != 'collision' else 'success'
    runs[0].write_text(''.join(json.dumps(row) + '\n' for row in bad))
    rc = analyze.main(['analyze', str(tmp_path / 'run1'), '-o', str(out), '--no-plot',
                       '--compare', str(runs[0])])
    assert rc == 1
    assert 'episode 1: outcome' in capsys.readouterr().out


def test_plot_learning_curves_draws_groups(tmp_path):
    table = episode_table((m.topic, i, m.msg) for i, m in enumerate(stream(5, 8, 1)))
    path = plot_learning_curves({'a': [table], 'b': [table, table[:2]]}, tmp_path / 'c.png')
    assert path.read_bytes()[:4] == b'\x89PNG'


# -- replay timing ------------------------------------------------------------------------------
def test_replay_schedule_rate_offset_and_topic_filter():
    msgs = [BagMessage('/a' if i % 2 else '/b', 'x/msg/Y', 1_000_000_000 + i * 100_000_000,
                       bytes([i])) for i in range(10)]
    plan = list(replay_schedule(msgs, 1_000_000_000, ReplayParams()))
    assert [round(t, 9) for t, _ in plan] == [round(i * 0.1, 9) for i in range(10)]
    plan = list(replay_schedule(msgs, 1_000_000_000, ReplayParams(rate=2.0, start_offset=0.3,
                                                                  topics=('/a',))))
    assert [m.data[0] for _, m in plan] == [3, 5, 7, 9]
    assert np.allclose([t for t, _ in plan], [0.0, 0.1, 0.2, 0.3])
    for bad in (dict(rate=0), dict(rate=float('nan')), dict(start_offset=-1.0)):
        with pytest.raises(ValueError):
            ReplayParams(**bad)


def test_synthetic_run_rejects_bad_parameters():
    with pytest.raises(ValueError, match='outcome_weights'):
        list(synthetic_run(np.random.default_rng(0), SyntheticParams(outcome_weights=(0, 0))))


def test_bag_library_never_imports_rclpy():
    code = ('import sys; import sct_learner.bags as b; import sct_learner.bags.analyze, '
            'sct_learner.bags.plots, sct_learner.bags.replay, sct_learner.bags.synthetic; '
            'print("rclpy" in sys.modules)')
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          timeout=60, env=dict(os.environ))
    assert done.stdout.strip() == 'False', done.stderr
