# Copyright 2015 Open Source Robotics Foundation, Inc.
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

from ament_pep257.main import main
import pytest

REPO = Path(__file__).resolve().parents[1]
PATHS = ['arm_kinematics', 'bench', 'setup.py', 'test', 'tools']
EXCLUDES = ['.venv', 'build', 'install', 'log']


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257(monkeypatch):
    monkeypatch.chdir(REPO)
    paths = [str(REPO / p) for p in PATHS if (REPO / p).exists()]
    rc = main(argv=paths + ['--exclude'] + [str(REPO / e) for e in EXCLUDES])
    assert rc == 0, 'Found code style errors / warnings'
