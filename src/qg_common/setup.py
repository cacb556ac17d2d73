from glob import glob

from setuptools import find_packages, setup

package_name = 'qg_common'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/scenarios', glob('scenarios/*.yaml')),
        ('share/' + package_name + '/scenarios/friction_tables', glob('scenarios/friction_tables/*')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='qg developers',
    maintainer_email='qg@example.com',
    description='What every qg node shares: scenario schema and files, topics, QoS, node runner, errors.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
)
