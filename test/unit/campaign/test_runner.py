"""Running campaigns: the same rows on 1, 2 or 4 workers, a killed worker, a resumed run."""

import os
import signal
import time

import distributed
import numpy as np
import pytest
from quad_attitude_sim import campaign
from quad_attitude_sim.campaign import runner

DOCUMENT = {
    'campaign': {'runs': 230, 'duration': 2.0, 'seed': 7, 'block': 23},
    'inertia': {'scale': {'uniform': [0.8, 1.2]}, 'ratio': {'uniform': [0.9, 0.97]},
                'products': [{'uniform': [-2e-5, 2e-5], 'zero': 0.5}, 0.0, 0.0]},
    'actuator_time_constant': {'uniform': [0.00625, 0.03], 'zero': 0.3},
    'gyro': {'noise_density': {'uniform': [0.0, 2e-4]}, 'bias_random_walk': 3.88e-5},
    'disturbance': {'profile': 'turbulence', 'sigma': [{'uniform': [0.0, 0.01]}, 0.005, 0.0]},
    'setpoint': {'roll': {'uniform': [-0.6, 0.6]}, 'pitch': {'uniform': [-0.6, 0.6]}},
    'pass': {'settling_time': 1.2, 'peak_error': 0.05},
}


@pytest.fixture(scope='module')
def config():
    return campaign.parse(DOCUMENT)


@pytest.fixture(scope='module')
def reference(config, tmp_path_factory):
    out = tmp_path_factory.mktemp('one')
    done = campaign.run(config, str(out), workers=1, figures=False)
    return runner.read(done['results']), done['results']


@pytest.fixture(scope='module')
def cluster():
    # The tests' local cluster: 2 worker processes, one thread each.
    with runner.local_cluster(2) as local, distributed.Client(local) as client:
        yield client


def test_one_block_per_row_group_every_run_once_in_index_order(config, reference):
    import pyarrow.parquet as pq
    table, path = reference
    assert table.num_rows == config.runs
    assert table.column('index').to_pylist() == list(range(config.runs))
    assert pq.ParquetFile(path).metadata.num_row_groups == config.blocks


def test_two_worker_processes_and_four_worker_threads_give_the_same_table(config, reference,
                                                                          cluster, tmp_path):
    two = campaign.run(config, str(tmp_path / 'two'), client=cluster, figures=False)
    assert runner.read(two['results']).equals(reference[0])
    # Threads in this process (numba releases the GIL), over Dask's in-process transport.
    with runner.local_cluster(4, processes=False) as local, distributed.Client(local) as client:
        four = campaign.run(config, str(tmp_path / 'four'), client=client, figures=False)
    assert runner.read(four['results']).equals(reference[0])


def test_a_resumed_campaign_runs_only_the_missing_blocks(config, reference, tmp_path):
    out = str(tmp_path / 'resumed')
    campaign.run(config, out, workers=1, figures=False)
    for block in (3, 7):
        os.remove(os.path.join(out, 'parts', f'block-{block:06d}.parquet'))
    os.remove(os.path.join(out, runner.RESULTS))
    ran = []
    done = campaign.run(config, out, workers=1, resume=True, figures=False, on_block=ran.append)
    assert sorted(ran) == [3, 7] and done['runs_run'] == 2 * config.block
    assert runner.read(done['results']).equals(reference[0])
    # Another campaign in the same folder is refused, changing nothing.
    other = campaign.parse(dict(DOCUMENT, campaign=dict(DOCUMENT['campaign'], seed=8)))
    with pytest.raises(campaign.config.ParameterError, match='another campaign'):
        campaign.run(other, out, resume=True, figures=False)
    assert runner.read(done['results']).equals(reference[0])


def test_a_worker_killed_mid_campaign_loses_no_finished_block(config, reference, cluster,
                                                              tmp_path):
    pids = cluster.run(os.getpid)
    killed = []

    def kill_one(block):
        if not killed:
            victim = sorted(pids.values())[0]
            os.kill(victim, signal.SIGKILL)
            killed.append(victim)
    # Slower blocks, so that the kill lands while blocks are still running on that worker.
    slow = campaign.parse(dict(DOCUMENT, campaign=dict(DOCUMENT['campaign'], duration=6.0,
                                                       runs=460, block=23)))
    start = time.perf_counter()
    done = campaign.run(slow, str(tmp_path / 'killed'), client=cluster, figures=False,
                        on_block=kill_one)
    assert killed and time.perf_counter() - start < 600
    table = runner.read(done['results'])
    assert table.column('index').to_pylist() == list(range(slow.runs))
    # Every row is the row of an undisturbed run.
    alone = campaign.run(slow, str(tmp_path / 'alone'), workers=1, figures=False)
    assert table.equals(runner.read(alone['results']))
    assert not np.isin(killed[0], list(cluster.run(os.getpid).values()))


def test_a_figure_no_run_of_a_block_reached_is_stored_as_null_of_its_type(tmp_path):
    # The step comes after the run's end in every run: the step figures are null, float64.
    late = campaign.parse({'campaign': {'runs': 10, 'duration': 0.5, 'block': 4},
                           'setpoint': {'time': 2.0}})
    done = campaign.run(late, str(tmp_path / 'late'), workers=1, figures=False)
    table = runner.read(done['results'])
    assert str(table.schema.field('rise_time').type) == 'double'
    assert table.column('rise_time').null_count == 10
    assert table.column('peak_error').null_count == 0
