from setuptools import find_packages, setup

package_name = 'qg_mujoco'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        # The paper's stage (the repo's models/, linked here): the node's default model.
        ('share/' + package_name + '/models', ['models/paper_stage.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='qg developers',
    maintainer_email='qg@example.com',
    description='A MuJoCo stage (any MJCF file) as the plant of the qg node graph.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'plant = qg_mujoco.node:main',
        ],
    },
)
