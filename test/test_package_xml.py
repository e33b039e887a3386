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

"""package.xml follows package format 3, checked offline by catkin_pkg (the rosdep parser)."""

from pathlib import Path

import pytest

package = pytest.importorskip('catkin_pkg.package')

ROOT = Path(__file__).resolve().parent.parent


def test_package_xml_is_a_valid_format_3_manifest():
    pkg = package.parse_package(str(ROOT / 'package.xml'))
    assert pkg.package_format == 3 and pkg.name == 'pneumatic_servo'
    assert pkg.get_build_type() == 'ament_python'
    exec_deps = {d.name for d in pkg.exec_depends}
    assert {'rclpy', 'control_msgs', 'diagnostic_msgs', 'python3-numpy'} <= exec_deps
    assert {'ament_copyright', 'ament_flake8', 'ament_pep257', 'ament_xmllint',
            'python3-pytest'} <= {d.name for d in pkg.test_depends}


def test_setup_py_version_matches_package_xml():
    text = (ROOT / 'setup.py').read_text()
    assert f"version='{package.parse_package(str(ROOT / 'package.xml')).version}'" in text


def test_the_declared_licence_ships_as_its_text():
    pkg = package.parse_package(str(ROOT / 'package.xml'))
    assert [str(lic) for lic in pkg.licenses] == ['Apache-2.0']
    text = (ROOT / 'LICENSE').read_text()
    assert 'Apache License' in text and 'Version 2.0, January 2004' in text
    assert 'END OF TERMS AND CONDITIONS' in text
