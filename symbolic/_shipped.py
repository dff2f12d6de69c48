"""The generated numeric code of the built-in tasks and users
(symbolic/cache.py, "Shipped code of the paper's models"); written by
symbolic.cache.write_shipped() from the sympy derivation (sympy 1.14.0).
Do not edit: a change of symbolic/derive.py or symbolic/timing.py makes it
stale (unused) until it is written again."""

ENTRIES = {'path-human': {'key': {'derive_sha256': 'bfe53fbaad65b25d03df810bf24dbb28988ef44d5d18741f82bdd10328a8d054',
                        'format': 1,
                        'task': 'path',
                        'user': 'human'},
                'payload': {'beta_e_zero': True,
                            'coefficients': 'def _lambdifygenerated(c, c_tau, k_d, F, '
                                            's, K_h):\n'
                                            '    return [0, F*c*k_d*(1 - c_tau)/(k_d - '
                                            '1), c*c_tau]\n',
                            'coefficients_name': '_lambdifygenerated',
                            'rotation': None,
                            'rotation_name': None},
                'sha256': '1e324b74695a35fe7aecdfbd9af22d33e2c8e3ba2ad6a43b70edbe3a1754f26b'},
 'path-perfect': {'key': {'derive_sha256': 'bfe53fbaad65b25d03df810bf24dbb28988ef44d5d18741f82bdd10328a8d054',
                          'format': 1,
                          'task': 'path',
                          'user': 'perfect'},
                  'payload': {'beta_e_zero': True,
                              'coefficients': 'def _lambdifygenerated(c, c_tau, k_d, '
                                              'F, s, K_h):\n'
                                              '    return [0, F*c*k_d*(1 - c_tau)/(k_d '
                                              '- 1), 0]\n',
                              'coefficients_name': '_lambdifygenerated',
                              'rotation': None,
                              'rotation_name': None},
                  'sha256': '5d4c8c35a026ebe59afa81412de9e6cd1b0f4c98529c624c9b1a5e79bed2d04f'},
 'rcm-human': {'key': {'derive_sha256': 'bfe53fbaad65b25d03df810bf24dbb28988ef44d5d18741f82bdd10328a8d054',
                       'format': 1,
                       'task': 'rcm',
                       'user': 'human'},
               'payload': {'beta_e_zero': True,
                           'coefficients': 'def _lambdifygenerated(c, c_tau, k_d, F, '
                                           's, K_h):\n'
                                           '    return [0, F*c*k_d*(c_tau - 1)/(1 - '
                                           'k_d), c*c_tau]\n',
                           'coefficients_name': '_lambdifygenerated',
                           'rotation': 'def _lambdifygenerated(c, c_tau, k_d, F, s, '
                                       'K_h, T, age):\n'
                                       '    x0 = F*T*c\n'
                                       '    x1 = (1/2)*x0\n'
                                       '    return 2*sin(x1)*cos(age*x0 + '
                                       'x1)/(F*T*c)\n',
                           'rotation_name': '_lambdifygenerated'},
               'sha256': '50f042ab6dc4bbe97596dd2cdc35aea369d680143c613bcac337caa759a2076f'},
 'rcm-perfect': {'key': {'derive_sha256': 'bfe53fbaad65b25d03df810bf24dbb28988ef44d5d18741f82bdd10328a8d054',
                         'format': 1,
                         'task': 'rcm',
                         'user': 'perfect'},
                 'payload': {'beta_e_zero': True,
                             'coefficients': 'def _lambdifygenerated(c, c_tau, k_d, F, '
                                             's, K_h):\n'
                                             '    return [0, F*c*k_d*(c_tau - 1)/(1 - '
                                             'k_d), 0]\n',
                             'coefficients_name': '_lambdifygenerated',
                             'rotation': 'def _lambdifygenerated(c, c_tau, k_d, F, s, '
                                         'K_h, T, age):\n'
                                         '    x0 = F*T*c\n'
                                         '    x1 = (1/2)*x0\n'
                                         '    return 2*sin(x1)*cos(age*x0 + '
                                         'x1)/(F*T*c)\n',
                             'rotation_name': '_lambdifygenerated'},
                 'sha256': '8d5d1dcbde982c603d4c388612dfe553d9f2886ae833faceee83bf003bb8810a'}}
