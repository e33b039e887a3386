# Copyright 2026 pneumatic_servo maintainers
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.


"""Shared fixture of the study and tuning tests: an in-process Dask cluster."""

import pytest


@pytest.fixture()
def client():
    """Return a client of an in-process cluster of one two-thread worker (skipped without Dask)."""
    distributed = pytest.importorskip('distributed')
    from pneumatic_servo.studies.execute import FREE_PORT
    with distributed.LocalCluster(processes=False, n_workers=1, threads_per_worker=2,
                                  dashboard_address=None, scheduler_kwargs=FREE_PORT) as cluster, \
            distributed.Client(cluster) as c:
        yield c
