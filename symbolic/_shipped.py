"""The generated numeric code of the built-in tasks and users
(symbolic/cache.py, "Shipped code of the paper's models"); written by
symbolic.cache.write_shipped() from the sympy derivation (sympy 1.14.0).
Do not edit: a change of symbolic/derive.py makes it stale (unused) until
it is written again."""

ENTRIES = {'path-human': {'key': {'derive_sha256': '70602c387198687aeccf1ca36a37fabc1e1d8311405cf91669dc18d95d14c6d3',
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
                'sha256': '233dfdf714cd93fbb4ce4a08feb836bd804bf9088caf34dce5d851ffeda63cf5'},
 'path-perfect': {'key': {'derive_sha256': '70602c387198687aeccf1ca36a37fabc1e1d8311405cf91669dc18d95d14c6d3',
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
                  'sha256': '7b7e802d7b28e286a6b9beb217061cfb0b03a73fcff0620eed79ade049e020ee'},
 'rcm-human': {'key': {'derive_sha256': '70602c387198687aeccf1ca36a37fabc1e1d8311405cf91669dc18d95d14c6d3',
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
               'sha256': '31e595cec14d35270a9f85d368d0b04d5644d97033609aa4fe6846a0f07703a9'},
 'rcm-perfect': {'key': {'derive_sha256': '70602c387198687aeccf1ca36a37fabc1e1d8311405cf91669dc18d95d14c6d3',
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
                 'sha256': '3a7d222cbd35750d412636278c8403a5a1bbd68731a8cfbb32469b898da0c5e6'}}
