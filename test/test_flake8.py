# Copyright 2017 Open Source Robotics Foundation, Inc.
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
#
# As written by `ros2 pkg create --build-type ament_python`, but checking the repo's own
# Python by absolute path, from the repo root, whatever pytest's cwd.

from pathlib import Path

from ament_flake8.main import main_with_errors
import pytest

REPO = Path(__file__).resolve().parents[1]
PATHS = ['arm_kinematics', 'bench', 'setup.py', 'test', 'tools']
EXCLUDES = ['.venv', 'build', 'install', 'log']


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8(monkeypatch):
    # ament_flake8 walks the cwd for folders to exclude.
    monkeypatch.chdir(REPO)
    paths = [str(REPO / p) for p in PATHS if (REPO / p).exists()]
    rc, errors = main_with_errors(
        argv=paths + ['--exclude'] + [str(REPO / e) for e in EXCLUDES])
    assert rc == 0, \
        'Found %d code style errors / warnings:\n' % len(errors) + \
        '\n'.join(errors)
